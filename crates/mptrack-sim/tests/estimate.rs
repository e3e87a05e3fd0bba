//! The filtering block on the test vehicle's noisy measurements.

use mptrack::estimate::{Filter, FilterKind, FilterParams};
use mptrack::model::{Input, State, idx};
use mptrack_sim::plant::{NoiseParams, Plant, PlantParams, Sensor};

const DT: f64 = 0.02;

#[test]
fn kalman_beats_raw_measurement_on_the_test_vehicle() {
    let x0 = State::new(0.0, 0.0, 0.0, 0.0, 20.0, 0.0);
    let mut plant = Plant::new(PlantParams::default(), &x0).unwrap();
    let mut sensor = Sensor::new(NoiseParams::default(), 11).unwrap();
    let p = FilterParams {
        kind: FilterKind::Kalman,
        ..Default::default()
    };
    let mut f = Filter::new(p, 4.0, 2.5, DT).unwrap();
    let (mut raw, mut filt) = ([0.0; 2], [0.0; 2]);
    let mut u = Input::zeros();
    let n = 1500;
    for k in 0..n {
        let truth = plant.state();
        let z = sensor.measure(&truth);
        let xh = f.update(&z, &u);
        if k >= 50 {
            for (j, i) in [idx::DELTA, idx::ALPHA].into_iter().enumerate() {
                raw[j] += (z[i] - truth[i]).powi(2);
                filt[j] += (xh[i] - truth[i]).powi(2);
            }
        }
        let t = k as f64 * DT;
        u = Input::new(0.04 * (0.8 * t).sin(), 0.8 * (0.4 * t).sin());
        plant.advance(&u, DT);
    }
    for j in 0..2 {
        assert!(filt[j] < raw[j], "channel {j}: {} >= {}", filt[j], raw[j]);
    }
}
