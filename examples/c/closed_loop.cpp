// The mptrack C API from C++17: a controller created from TOML text, a lane-change
// reference generated here, and a closed loop against a simple kinematic car, with every
// status checked. Exits non-zero on any failure (scripts/c_api_test.sh runs it plain and
// under AddressSanitizer and UndefinedBehaviorSanitizer).
//
//   closed_loop [config.toml]
//
// Without an argument the controller's settings are the inline TOML below; with one they
// are read from the file (a scenario file works: scenarios/lane_change.toml). Units: SI and
// radians; states [s, y, theta, delta, v, alpha], inputs [delta_in, alpha_in].

#include <mptrack.h>

#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

namespace {

// Owns a controller: mptrack_controller_free when it goes out of scope.
struct ControllerFree {
    void operator()(MptrackController* c) const { mptrack_controller_free(c); }
};
using Controller = std::unique_ptr<MptrackController, ControllerFree>;

// The controller's settings when no file is given (the paper's Sec. IV parameters).
const char* const kInlineToml = R"([optimizer]
dt = 0.1
horizon = 50
beta = 0.5
state_weight = [10, 10, 10, 0, 10, 0]
input_weight = [0.1, 0.1]

[feedback]
dt = 0.02
error_weight = [10, 5, 10, 1, 10, 1e-4]
input_weight = [1, 5]
)";

constexpr double kSpeed = 25.0;      // [m/s]
constexpr double kLaneWidth = 3.5;   // [m]
constexpr double kChangeStart = 3.0; // [s]
constexpr double kChangeTime = 4.0;  // [s]
constexpr double kWheelbase = 2.8;   // [m], the controller's default [vehicle]
constexpr double kRun = 12.0;        // [s] of closed loop
constexpr double kRefLength = 25.0;  // [s]: the run plus a 5 s horizon, with margin

int failures = 0;

void check(bool ok, const std::string& what) {
    if (!ok) {
        std::fprintf(stderr, "FAILED: %s\n", what.c_str());
        ++failures;
    }
}

// A left lane change at constant speed: y follows a cycloid from 0 to kLaneWidth between
// kChangeStart and kChangeStart + kChangeTime (zero slope and curvature at both ends);
// the heading is the path's. Rows every 0.1 s from t = t0.
std::vector<MptrackReferenceRow> lane_change(double t0) {
    std::vector<MptrackReferenceRow> rows;
    const double pi = std::acos(-1.0);
    for (int k = 0; k * 0.1 <= kRefLength + 1e-9; ++k) {
        const double t = t0 + 0.1 * k;
        const double tau = std::fmin(std::fmax((t - kChangeStart) / kChangeTime, 0.0), 1.0);
        const double y = kLaneWidth * (tau - std::sin(2 * pi * tau) / (2 * pi));
        const double dy_dt = kLaneWidth * (1 - std::cos(2 * pi * tau)) / kChangeTime;
        MptrackReferenceRow r{};
        r.t = t;
        r.s = kSpeed * t;
        r.y = y;
        r.theta = std::atan2(dy_dt, kSpeed);
        r.v = kSpeed;
        rows.push_back(r);
    }
    return rows;
}

// The car: eq. 2 (kinematic bicycle, first-order steering and acceleration lags), with a
// steering actuator 20 % slower than the controller's model, by explicit Euler at 1 ms.
void advance(double x[MPTRACK_NX], const double u[MPTRACK_NU], double dt) {
    const double steer_lag = 3.2, accel_lag = 2.5; // [1/s]
    const double h = 1e-3;
    const int n = static_cast<int>(std::lround(dt / h));
    for (int i = 0; i < n; ++i) {
        const double d[MPTRACK_NX] = {
            x[4] * std::cos(x[2]),
            x[4] * std::sin(x[2]),
            x[4] / kWheelbase * std::tan(x[3]),
            steer_lag * (u[0] - x[3]),
            x[5],
            accel_lag * (u[1] - x[5]),
        };
        for (int j = 0; j < MPTRACK_NX; ++j) x[j] += h * d[j];
    }
}

std::string read_file(const char* path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return {};
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

// Creates a controller; on failure, returns null and leaves the error in `err`.
Controller make(const std::string& toml, const std::vector<MptrackReferenceRow>& rows,
                MptrackStatus* code, MptrackError* err) {
    MptrackController* raw = nullptr;
    *code = mptrack_controller_new(toml.data(), toml.size(), rows.data(), rows.size(),
                                   nullptr, 0, &raw, err);
    return Controller(raw);
}

// The error path: bad settings, a bad reference, a NULL pointer.
void errors() {
    const auto rows = lane_change(0.0);
    MptrackError err;
    MptrackStatus code;

    Controller c = make("[optimizer]\nhorizon = 30\n[feedback]\ndt = -1.0\n", rows, &code, &err);
    std::printf("bad TOML: %s (%d), field %s, line %u: %s\n", mptrack_status_name(code), code,
                err.field, err.line, err.message);
    check(!c && code == MPTRACK_ERR_SETTINGS && err.code == code, "settings error code");
    check(std::strcmp(err.field, "feedback.dt") == 0 && err.line == 4, "field and line named");
    check(std::strstr(err.message, "feedback.dt") != nullptr, "message names the field");

    c = make("[optimizer]\nhorizn = 30\n", rows, &code, &err);
    std::printf("unknown key: %s: %s\n", mptrack_status_name(code), err.message);
    check(code == MPTRACK_ERR_SETTINGS && std::strcmp(err.field, "optimizer.horizn") == 0,
          "unknown field named");

    auto bad = rows;
    bad[7].t = bad[6].t;
    c = make("", bad, &code, &err);
    std::printf("bad reference: %s, row %zu, field %s: %s\n", mptrack_status_name(code),
                err.row, err.field, err.message);
    check(code == MPTRACK_ERR_REFERENCE && err.row == 8 && std::strcmp(err.field, "t") == 0,
          "reference error with its row");

    code = mptrack_controller_new(nullptr, 0, rows.data(), rows.size(), nullptr, 0, nullptr,
                                  &err);
    check(code == MPTRACK_ERR_NULL && std::strcmp(err.field, "out") == 0, "NULL out refused");
    MptrackStepOutput out;
    const double x[MPTRACK_NX] = {};
    code = mptrack_controller_step(nullptr, 0.0, x, &out, nullptr);
    check(code == MPTRACK_ERR_NULL, "NULL controller refused (err may be NULL)");
    mptrack_controller_free(nullptr); // a no-op
}

// The closed loop: 12 s of the lane change, a re-published reference halfway, then the
// rejected steps.
void closed_loop(const std::string& toml, const char* origin) {
    auto rows = lane_change(0.0);
    MptrackError err;
    MptrackStatus code;
    Controller ctl = make(toml, rows, &code, &err);
    if (!ctl) {
        std::fprintf(stderr, "FAILED: mptrack_controller_new (%s): %s\n", origin, err.message);
        ++failures;
        return;
    }
    double dt = 0.0, dt_opt = 0.0;
    check(mptrack_controller_dt(ctl.get(), &dt, &dt_opt, &err) == MPTRACK_OK, "dt");
    std::printf("controller from %s: dt = %g s, optimizer dt = %g s\n", origin, dt, dt_opt);
    check(dt > 0.0 && dt_opt >= dt, "positive intervals");

    double x[MPTRACK_NX] = {0.0, 0.0, 0.0, 0.0, kSpeed, 0.0};
    MptrackStepOutput out{};
    int solved = 0, odd = 0, steps = 0;
    double worst = 0.0, solve_us = 0.0;
    const int n = static_cast<int>(std::lround(kRun / dt));
    for (int k = 0; k <= n; ++k) {
        const double t = k * dt;
        if (k == n / 2) {
            // Halfway the planner publishes again (the same manoeuvre, re-sampled from now).
            auto fresh = lane_change(0.0);
            code = mptrack_controller_set_reference(ctl.get(), fresh.data(), fresh.size(), &err);
            check(code == MPTRACK_OK, std::string("set_reference: ") + err.message);
        }
        code = mptrack_controller_step(ctl.get(), t, x, &out, &err);
        if (code != MPTRACK_OK) {
            std::fprintf(stderr, "FAILED: step at t = %g s: %s\n", t, err.message);
            ++failures;
            return;
        }
        ++steps;
        check(std::isfinite(out.u_cmd[0]) && std::isfinite(out.u_cmd[1]), "finite command");
        if (out.status == MPTRACK_STEP_SOLVED) {
            ++solved;
            solve_us = std::fmax(solve_us, out.solve_time_us);
        } else if (out.status != MPTRACK_STEP_TRACKING) {
            ++odd;
            std::fprintf(stderr, "t = %.2f s: status %s\n", t,
                         mptrack_step_status_name(out.status));
        }
        // Lateral error to the reference at t (rows every 0.1 s; linear interpolation).
        const std::size_t i = static_cast<std::size_t>(t / 0.1);
        const double w = t / 0.1 - static_cast<double>(i);
        const double y_ref = rows[i].y + w * (rows[i + 1].y - rows[i].y);
        worst = std::fmax(worst, std::fabs(x[1] - y_ref));
        if (k % 100 == 0) {
            std::printf("t = %5.2f s  y = %6.3f m  delta_in = %+.4f rad  alpha_in = %+.3f m/s^2  %s\n",
                        t, x[1], out.u_cmd[0], out.u_cmd[1],
                        mptrack_step_status_name(out.status));
        }
        advance(x, out.u_cmd, dt);
    }
    std::printf("%d steps, %d solves (slowest %.0f us), %d unusual; largest lateral error "
                "%.3f m; final y %.3f m\n",
                steps, solved, solve_us, odd, worst, x[1]);
    check(odd == 0, "every step tracked or solved");
    check(solved >= static_cast<int>(kRun / dt_opt), "a solve every optimizer dt");
    // Measured: 0.002 m (inline and lane_change.toml); the bound leaves room for other
    // settings files, not for a broken loop (an untracked lane change errs by metres).
    check(worst < 0.05, "tracks the lane change within 5 cm");
    check(std::fabs(x[1] - kLaneWidth) < 0.1, "ends in the left lane");

    // A measurement that is not finite is a status, not an error: the command is held.
    const double nan_state[MPTRACK_NX] = {NAN, 0, 0, 0, 0, 0};
    const double held = out.u_cmd[0];
    code = mptrack_controller_step(ctl.get(), (n + 1) * dt, nan_state, &out, &err);
    check(code == MPTRACK_OK && out.status == MPTRACK_STEP_MEASUREMENT_REJECTED &&
              out.u_cmd[0] == held,
          "a NaN measurement is rejected with a status");
    // So is a time that goes backwards.
    code = mptrack_controller_step(ctl.get(), 1.0, x, &out, &err);
    check(code == MPTRACK_OK && out.status == MPTRACK_STEP_TIME_WENT_BACKWARDS &&
              out.previous_t == n * dt,
          "time going backwards is a status");
    bool has_error = true;
    check(mptrack_controller_last_error(ctl.get(), &has_error, &err) == MPTRACK_OK &&
              !has_error,
          "no optimizer error");
}

} // namespace

int main(int argc, char** argv) {
    std::printf("mptrack %s\n", mptrack_version());
    errors();
    std::string toml = kInlineToml;
    const char* origin = "the inline TOML";
    if (argc > 1) {
        toml = read_file(argv[1]);
        origin = argv[1];
        check(!toml.empty(), std::string("cannot read ") + argv[1]);
    }
    closed_loop(toml, origin);
    if (failures != 0) {
        std::fprintf(stderr, "%d check(s) failed\n", failures);
        return 1;
    }
    std::printf("all checks passed\n");
    return 0;
}
