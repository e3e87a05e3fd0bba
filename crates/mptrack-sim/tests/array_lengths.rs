//! Every fixed-size array key refuses a wrong length, naming the key and the length it
//! expects (issue 20: the extra entries used to be dropped without a word).

use mptrack_sim::scenario::Scenario;

/// `(TOML, key, expected length)`: each key with one entry too many or too few.
const CASES: &[(&str, &str, usize)] = &[
    (
        "[optimizer]\nstate_weight = [10, 10, 10, 0, 10, 0, 1]",
        "state_weight",
        6,
    ),
    (
        "[optimizer]\nstate_weight = [10, 10, 10, 0, 10]",
        "state_weight",
        6,
    ),
    (
        "[optimizer]\nsteer_input_limits = [-0.1, 0.1, 0.2]",
        "steer_input_limits",
        2,
    ),
    (
        "[optimizer]\ninput_weight = [0.1, 0.1, 0.1]",
        "input_weight",
        2,
    ),
    (
        "[optimizer]\ndifference_weights = [[1, 1, 1]]",
        "difference_weights",
        2,
    ),
    (
        "[optimizer]\nsteer_rate_limits = [-1, 0, 1]",
        "steer_rate_limits",
        2,
    ),
    (
        "[[optimizer.state_constraints]]\ng = [0, 1, 0, 0, 0, 0, 0]\nh = 3",
        "g",
        6,
    ),
    ("[initial]\nstate = [0, 0, 0, 0, 20, 0, 0]", "state", 6),
    (
        "[initial]\nprevious_inputs = [[0, 0, 0]]",
        "previous_inputs",
        2,
    ),
    ("[host]\nstate = [0, 1.75, 0, 25, 1]", "state", 4),
    (
        "[feedback]\nerror_weight = [10, 5, 10, 1, 10, 1e-4, 1]",
        "error_weight",
        6,
    ),
    (
        "[feedback]\nterminal_weight = [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]",
        "terminal_weight",
        12,
    ),
    ("[feedback]\nintegrate = [true, true]", "integrate", 6),
    (
        "[feedback]\ndesign_lag_factor = [0.7]",
        "design_lag_factor",
        2,
    ),
    ("[controller]\nheadroom = [0.01, 0.25, 0]", "headroom", 2),
    ("[road]\norigin = [0, 0]", "origin", 3),
    ("[faults.spike]\ntime = 1.0\noffset = [0, 0.5]", "offset", 6),
];

#[test]
fn a_wrong_length_is_an_error_naming_the_key_and_the_length() {
    for (text, key, n) in CASES {
        let e = Scenario::from_toml_str(text)
            .err()
            .unwrap_or_else(|| panic!("accepted: {text}"))
            .to_string();
        assert!(e.contains(key), "{text}: {e}");
        assert!(e.contains(&format!("exactly {n} entries")), "{text}: {e}");
    }
}

#[test]
fn the_right_lengths_still_parse() {
    let text = "[optimizer]\nstate_weight = [10, 10, 10, 0, 10, 0]\ndifference_weights = [[1, 1], [2, 2]]\n\
                [feedback]\nterminal_weight = [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n\
                [initial]\nprevious_inputs = [[0, 0], [0.01, 0]]\n";
    let sc = Scenario::from_toml_str(text).unwrap();
    assert_eq!(
        sc.optimizer.difference_weights,
        vec![[1.0, 1.0], [2.0, 2.0]]
    );
    assert_eq!(sc.feedback.terminal_weight, Some([1.0; 12]));
}
