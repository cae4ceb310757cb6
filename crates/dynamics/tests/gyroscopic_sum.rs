//! The gyroscopic-sum switch (docs/design.md sections 2 and 7): `Vehicle::gyroscopic_sum`
//! `Unsigned` gives `M_g = -Jr (omega x e3) sum u_i` and `M_a = -Jr (sum u_dot_i) e3` in every
//! model and on every kernel, the yaw drag torque keeping the spins; `Signed` (the default) is
//! the physics, unchanged.
//!
//! N-E = r-E-L under the unsigned sum: `tests/equivalence.rs`.

use crate::common;

use common::{near_centre_state, random_vehicle_with};
use fastrotor_dynamics::nalgebra::Vector3;
use fastrotor_dynamics::rollout::Kernel;
use fastrotor_dynamics::{
    EulerSequence, GyroscopicSum, HeldBatch, InputBatch, ModelKind, ModelOptions, Record, Scheme,
    Shared, SimConfig, Simulator, State, Vehicle,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn unsigned(v: &Vehicle) -> Vehicle {
    Vehicle {
        gyroscopic_sum: GyroscopicSum::Unsigned,
        ..v.clone()
    }
}

#[test]
fn names_parse_and_signed_is_the_default() {
    for g in GyroscopicSum::ALL {
        assert_eq!(g.name().parse::<GyroscopicSum>().unwrap(), g);
        assert_eq!(g.name().to_uppercase().parse::<GyroscopicSum>().unwrap(), g);
    }
    let err = "absolute".parse::<GyroscopicSum>().unwrap_err().to_string();
    assert!(
        err.contains("gyroscopic_sum") && err.contains("absolute"),
        "{err}"
    );
    assert_eq!(GyroscopicSum::default(), GyroscopicSum::Signed);
    for name in Vehicle::PRESETS {
        assert_eq!(
            Vehicle::preset(name).unwrap().gyroscopic_sum,
            GyroscopicSum::Signed
        );
    }
}

#[test]
fn the_mixer_sums_speeds_unsigned_and_keeps_the_drag_torque_signed() {
    let signed = Vehicle::paper();
    let u = [470.0, 480.0, 475.0, 478.0];
    let a = signed.mixer().unwrap().drive(|i| u[i]);
    let b = unsigned(&signed).mixer().unwrap().drive(|i| u[i]);
    assert_eq!(a.spin, u[0] - u[1] + u[2] - u[3]);
    assert_eq!(b.spin, ((u[0] + u[1]) + u[2]) + u[3]);
    // Thrust and moments (the yaw drag torque with its spins) are the same bits.
    assert_eq!(a.thrust.to_bits(), b.thrust.to_bits());
    for k in 0..3 {
        assert_eq!(a.torque[k].to_bits(), b.torque[k].to_bits());
    }
    assert_eq!(
        signed.mixer().unwrap().matrix(),
        unsigned(&signed).mixer().unwrap().matrix()
    );
    let ud = [10.0, -20.0, 5.0, 7.0];
    let c = unsigned(&signed)
        .mixer()
        .unwrap()
        .drive_with_rate(|i| u[i], |i| ud[i]);
    assert_eq!(c.spin_rate, 2.0);
}

/// At `eta = 0` (`W = I` for `zyx`, so `J_R = J`, `W^T = I` and `omega = eta_dot`), the unsigned
/// vehicle's `eta_ddot` differs from the signed one's by exactly
/// `J^-1 (-Jr (omega x e3) (U - S) - Jr (U_dot - S_dot) e3)` in every model, with
/// `U = sum u_i`, `S = sum s_i u_i` (and their rates): the switch acts on `M_g` and `M_a` only.
#[test]
fn unsigned_changes_only_the_gyroscopic_and_rotor_acceleration_torques() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..20 {
        let veh = random_vehicle_with(&mut rng, 4);
        let spins: Vec<f64> = veh.rotors.iter().map(|r| r.spin).collect();
        let mut q = State::zeros();
        for i in 9..12 {
            q[i] = rng.random_range(-2.0..2.0);
        }
        q[6] = 1.0;
        let u: Vec<f64> = (0..4).map(|_| rng.random_range(300.0..700.0)).collect();
        let ud: Vec<f64> = (0..4).map(|_| rng.random_range(-500.0..500.0)).collect();
        let (s, su): (f64, f64) = (
            spins.iter().zip(&u).map(|(s, x)| s * x).sum(),
            u.iter().sum(),
        );
        let (sd, sud): (f64, f64) = (
            spins.iter().zip(&ud).map(|(s, x)| s * x).sum(),
            ud.iter().sum(),
        );
        let omega = Vector3::new(q[9], q[10], q[11]);
        let jr = veh.rotor_inertia;
        let j_inv = veh.inertia.try_inverse().unwrap();
        for model in ModelKind::ALL {
            for ra in [false, true] {
                let config = SimConfig {
                    model,
                    options: ModelOptions {
                        rotor_acceleration: ra,
                        ..ModelOptions::default()
                    },
                    ..SimConfig::default()
                };
                let d = |v: &Vehicle| {
                    Simulator::new(v.clone(), config)
                        .unwrap()
                        .derivative(&q, &u, Some(&ud))
                        .unwrap()
                };
                let (a, b) = (d(&veh), d(&unsigned(&veh)));
                let mut dm = -jr * omega.cross(&Vector3::z()) * (su - s);
                if ra {
                    dm.z -= jr * (sud - sd);
                }
                let want = j_inv * dm;
                let got = Vector3::new(b[9] - a[9], b[10] - a[10], b[11] - a[11]);
                assert!(
                    (got - want).amax() <= 1e-9 * (1.0 + a.fixed_rows::<3>(9).amax()),
                    "{model} ra={ra}: got {got:?}, want {want:?}"
                );
                assert!(want.amax() > 1e-3, "{model}: the switch must matter here");
                // Positions and translational accelerations are untouched.
                for i in 0..9 {
                    assert_eq!(a[i].to_bits(), b[i].to_bits(), "{model} component {i}");
                }
            }
        }
    }
}

/// The fast kernels take the switch from the same mixer column (`VehicleLanes::new`): a batch of
/// per-trajectory vehicles, signed and unsigned mixed in one vector, equals each vehicle flown
/// alone bit for bit, agrees with the reference path to rounding, and the unsigned trajectories
/// differ from their signed twins (trajectories stopped at a singularity are left out).
#[test]
fn fast_kernels_and_fleets_carry_the_switch() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let (batch, steps) = (8usize, 60usize);
    let vehicles: Vec<Vehicle> = (0..batch)
        .map(|b| {
            let v = random_vehicle_with(&mut rng, 4);
            if b % 2 == 1 {
                unsigned(&v)
            } else {
                v
            }
        })
        .collect();
    let twins: Vec<Vehicle> = vehicles
        .iter()
        .map(|v| Vehicle {
            gyroscopic_sum: GyroscopicSum::Signed,
            ..v.clone()
        })
        .collect();
    let q0: Vec<State> = (0..batch)
        .map(|_| near_centre_state(&mut rng, EulerSequence::Zyx) * 0.2)
        .collect();
    let held: Vec<f64> = (0..batch * steps * 4)
        .map(|i| vehicles[i / (steps * 4)].hover_speed() * rng.random_range(0.99..1.01))
        .collect();
    let held = HeldBatch::new(&held, batch, steps, 4).unwrap();
    let per = (steps + 1) * 12;
    let mut kernels: Vec<Kernel> = [Kernel::Avx2, Kernel::Avx512]
        .into_iter()
        .filter(|k| k.is_supported())
        .collect();
    kernels.push(Kernel::Reference);
    for model in ModelKind::ALL {
        let cfg = SimConfig {
            model,
            scheme: Scheme::Ode3,
            dt: 0.01,
            record: Record::All,
            ..SimConfig::default()
        };
        let run = |k: Kernel, vs: &[Vehicle]| {
            let sim = Simulator::new(Vehicle::paper(), cfg)
                .unwrap()
                .with_kernel(k)
                .unwrap();
            let (q, outcomes) = sim
                .rollout_batch_vehicles(vs, &q0, &held, steps, Some(2))
                .unwrap();
            let ok: Vec<bool> = outcomes.iter().map(|o| o.is_ok()).collect();
            assert!(
                ok.iter().filter(|&&x| x).count() >= batch - 2,
                "{model} {k:?}: {outcomes:?}"
            );
            (q, ok)
        };
        let (reference, ok) = run(Kernel::Reference, &vehicles);
        let (signed, _) = run(Kernel::Reference, &twins);
        for b in (1..batch).step_by(2).filter(|&b| ok[b]) {
            let s = b * per..(b + 1) * per;
            let diff = reference[s.clone()]
                .iter()
                .zip(&signed[s])
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(
                diff > 1e-9,
                "{model}: unsigned trajectory {b} equals its signed twin"
            );
        }
        for &k in &kernels {
            let (q, ok_k) = run(k, &vehicles);
            assert_eq!(ok_k, ok, "{model} {k:?}");
            for b in (0..batch).filter(|&b| ok[b]) {
                let alone = Simulator::new(vehicles[b].clone(), cfg)
                    .unwrap()
                    .with_kernel(k)
                    .unwrap();
                let (qb, _) = alone
                    .rollout_batch(&q0[b..b + 1], &Shared(held.get(b)), steps, Some(1))
                    .unwrap();
                let mine = &q[b * per..(b + 1) * per];
                assert!(
                    qb.iter().zip(mine).all(|(x, y)| x.to_bits() == y.to_bits()),
                    "{model} {k:?} trajectory {b}: alone differs from the batch"
                );
                let r = &reference[b * per..(b + 1) * per];
                for (x, y) in mine.chunks(12).zip(r.chunks(12)) {
                    let scale = 1.0 + y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    let err = x
                        .iter()
                        .zip(y)
                        .map(|(a, c)| (a - c).abs())
                        .fold(0.0, f64::max);
                    assert!(
                        err <= 1e-11 * scale,
                        "{model} {k:?} trajectory {b}: {err:e}"
                    );
                }
            }
        }
    }
}
