//! The config: defaults valid, unknown keys refused, partial configs filled from the
//! defaults, and every refusal one line naming its key.

use serde::de::value::{Error as DeError, MapDeserializer};
use serde::de::IntoDeserializer;
use serde::Deserialize;
use uam_estimator::{Estimator, EstimatorConfig};

fn parse(pairs: &[(&'static str, f64)]) -> Result<EstimatorConfig, DeError> {
    let map = MapDeserializer::<_, DeError>::new(
        pairs
            .iter()
            .map(|(k, v)| (k.into_deserializer(), v.into_deserializer())),
    );
    EstimatorConfig::deserialize(map)
}

#[test]
fn defaults_are_valid_and_partial_configs_keep_them() {
    EstimatorConfig::default().validate().unwrap();
    let cfg = parse(&[("period_s", 0.002), ("max_latency_s", 0.012)]).unwrap();
    assert_eq!(
        cfg,
        EstimatorConfig {
            period_s: 0.002,
            max_latency_s: 0.012,
            ..EstimatorConfig::default()
        }
    );
    cfg.validate().unwrap();
}

#[test]
fn unknown_keys_are_refused() {
    let e = parse(&[("gyro_nosie", 1e-4)]).unwrap_err().to_string();
    assert!(e.contains("gyro_nosie"), "{e}");
}

#[test]
fn a_refusal_names_its_key() {
    let d = EstimatorConfig::default;
    let cases = [
        (
            EstimatorConfig {
                period_s: 0.0,
                ..d()
            },
            "period_s",
        ),
        (
            EstimatorConfig {
                gyro_noise: -1e-4,
                ..d()
            },
            "gyro_noise",
        ),
        (
            EstimatorConfig {
                accel_bias_walk: f64::NAN,
                ..d()
            },
            "accel_bias_walk",
        ),
        (
            EstimatorConfig {
                mocap_position_sigma: 0.0,
                ..d()
            },
            "mocap_position_sigma",
        ),
        // 70 ms is more IMU history than the ring keeps at 1 kHz.
        (
            EstimatorConfig {
                max_latency_s: 0.07,
                ..d()
            },
            "max_latency_s",
        ),
        (
            EstimatorConfig {
                mocap_timeout_s: -1.0,
                ..d()
            },
            "mocap_timeout_s",
        ),
        (
            EstimatorConfig {
                innovation_gate: -1.0,
                ..d()
            },
            "innovation_gate",
        ),
    ];
    for (cfg, key) in cases {
        let e = cfg.validate().unwrap_err();
        assert_eq!(e.key, key, "{e}");
        let line = e.to_string();
        assert!(line.starts_with(key) && !line.contains('\n'), "{line}");
        assert_eq!(Estimator::new(&cfg).unwrap_err(), e);
    }
    // The same latency fits at a slower control rate.
    let slow = EstimatorConfig {
        period_s: 0.002,
        max_latency_s: 0.07,
        ..d()
    };
    slow.validate().unwrap();
}
