//! The wrench filter: the tare removes a constant offset, and a step's samples lie on the
//! continuous first- and second-order (Butterworth) step responses.

use uam_estimator::{Rejected, WrenchConfig, WrenchFilter};

const DT: f64 = 0.001;

fn filter(tare_samples: u32, order: u8, cutoff_hz: f64) -> WrenchFilter {
    let cfg = WrenchConfig {
        tare_samples,
        order,
        cutoff_hz,
    };
    WrenchFilter::new(&cfg, DT).unwrap()
}

const OFFSET: [f64; 6] = [0.8, -0.3, -4.9, 0.02, -0.015, 0.004];

#[test]
fn the_tare_removes_a_constant_offset() {
    for order in [1, 2] {
        let mut f = filter(100, order, 10.0);
        // The offset with a zero-mean wiggle over the tare.
        for k in 0..100 {
            let w = if k % 2 == 0 { 0.01 } else { -0.01 };
            let out = f.update(&OFFSET.map(|o| o + w)).unwrap();
            assert_eq!(out, [0.0; 6], "zero while the tare is measured");
        }
        let tare = f.tare().unwrap();
        for (t, o) in tare.iter().zip(OFFSET) {
            assert!((t - o).abs() < 1e-12, "tare {tare:?}");
        }
        // The offset alone reads zero; the offset plus a load reads the load.
        for _ in 0..1000 {
            let out = f.update(&OFFSET).unwrap();
            assert!(out.iter().all(|v| v.abs() < 1e-12), "{out:?}");
        }
        let load = [1.0, 2.0, -3.0, 0.1, 0.2, -0.3];
        let mut out = [0.0; 6];
        for _ in 0..2000 {
            out = f
                .update(&std::array::from_fn(|i| OFFSET[i] + load[i]))
                .unwrap();
        }
        for (o, l) in out.iter().zip(load) {
            assert!((o - l).abs() < 1e-9, "order {order}: {out:?}");
        }
        // A new tare on the loaded sensor zeroes the load.
        f.retare();
        assert_eq!(f.tare(), None);
        for _ in 0..100 {
            f.update(&std::array::from_fn(|i| OFFSET[i] + load[i]))
                .unwrap();
        }
        let out = f
            .update(&std::array::from_fn(|i| OFFSET[i] + load[i]))
            .unwrap();
        assert!(out.iter().all(|v| v.abs() < 1e-12), "{out:?}");
        // An explicit tare.
        f.set_tare(&[0.0; 6]);
        assert_eq!(f.tare(), Some([0.0; 6]));
    }
}

#[test]
fn first_order_step_response_is_the_closed_form() {
    let fc = 10.0;
    let mut f = filter(0, 1, fc);
    let w = std::f64::consts::TAU * fc;
    let mut worst = 0.0f64;
    for n in 1..=500 {
        let y = f.update(&[1.0, -2.0, 0.5, 0.0, 3.0, -1.0]).unwrap();
        let want = 1.0 - (-w * n as f64 * DT).exp();
        worst = worst
            .max((y[0] - want).abs())
            .max((y[1] + 2.0 * want).abs());
        worst = worst.max((y[4] - 3.0 * want).abs());
        assert_eq!(y[3], 0.0);
    }
    assert!(worst < 1e-12, "{worst}");
}

#[test]
fn second_order_step_response_is_the_closed_form() {
    for fc in [5.0, 10.0, 40.0] {
        let mut f = filter(0, 2, fc);
        let w = std::f64::consts::TAU * fc;
        let zeta = std::f64::consts::FRAC_1_SQRT_2;
        let (sigma, wd) = (zeta * w, w * (1.0 - zeta * zeta).sqrt());
        let mut worst = 0.0f64;
        let mut peak = 0.0f64;
        for n in 1..=1000 {
            let y = f.update(&[1.0, 0.0, 0.0, 0.0, 0.0, -2.0]).unwrap();
            let t = n as f64 * DT;
            let want = 1.0 - (-sigma * t).exp() * ((wd * t).cos() + sigma / wd * (wd * t).sin());
            worst = worst
                .max((y[0] - want).abs())
                .max((y[5] + 2.0 * want).abs());
            peak = peak.max(y[0]);
        }
        assert!(worst < 1e-10, "{fc} Hz: {worst}");
        // Butterworth poles: a 4.3 % overshoot.
        assert!((peak - 1.0432).abs() < 1e-3, "{fc} Hz: peak {peak}");
    }
}

#[test]
fn a_nan_wrench_is_refused_and_changes_nothing() {
    let mut clean = filter(10, 2, 10.0);
    let mut dirty = filter(10, 2, 10.0);
    for k in 0..300 {
        let x = [k as f64 * 0.01; 6];
        let mut bad = x;
        bad[k % 6] = if k % 2 == 0 { f64::NAN } else { f64::INFINITY };
        assert_eq!(dirty.update(&bad), Err(Rejected::NotFinite));
        assert_eq!(dirty.update(&x), clean.update(&x));
    }
    assert_eq!(dirty.rejected(), 300);
    assert_eq!(clean.rejected(), 0);
}

#[test]
fn the_config_refuses_an_order_or_cutoff_it_cannot_build() {
    let bad = [
        (3, 10.0, "wrench.order"),
        (2, 0.0, "wrench.cutoff_hz"),
        (1, 500.0, "wrench.cutoff_hz"),
    ];
    for (order, cutoff_hz, key) in bad {
        let cfg = WrenchConfig {
            tare_samples: 1,
            order,
            cutoff_hz,
        };
        let e = WrenchFilter::new(&cfg, DT).unwrap_err();
        assert_eq!(e.key, key);
        assert!(!e.to_string().contains('\n'));
    }
}
