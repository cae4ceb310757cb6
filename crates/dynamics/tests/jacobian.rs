//! The exact Jacobians of `jacobian.rs` against independent evidence: fourth-order central
//! differences of the public `f64` paths (`Simulator::derivative_with`, one-step rollouts), the
//! values bit for bit, E-L against r-E-L through `J_R^-1 (I - W^T)`, and the step Jacobian as
//! the product rule through the tableau.

use fastrotor_dynamics::jacobian::{jacobian, jacobians, linearize, state_dim, step_jacobian, Map};
use fastrotor_dynamics::nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use fastrotor_dynamics::{
    layout, Drag, EulerSequence, Extras, HeldSpeeds, Kernel, ModelKind, ModelOptions, Motor,
    Scheme, SimConfig, Simulator, State, Vehicle, Wind,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DRAG: Drag = Drag {
    linear: [0.05, 0.05, 0.08],
    parasitic: [0.02, 0.02, 0.03],
    rotor: [2e-5, 1e-5],
};
const MOTOR: Motor = Motor {
    time_constant: 0.03,
    speed_min: 50.0,
    speed_max: 900.0,
};

fn vehicle(layout_name: &str, effects: bool) -> Vehicle {
    let mut v = Vehicle::paper();
    v.rotors = layout::by_name(layout_name, 0.225, None).unwrap();
    if effects {
        v.drag = DRAG;
        v.motor = MOTOR;
    }
    v
}

fn sim(v: &Vehicle, model: ModelKind, seq: EulerSequence, scheme: Scheme) -> Simulator {
    let options = ModelOptions {
        sequence: seq,
        ..ModelOptions::default()
    };
    let cfg = SimConfig {
        model,
        scheme,
        options,
        ..SimConfig::default()
    };
    Simulator::new(v.clone(), cfg)
        .unwrap()
        .with_kernel(Kernel::Reference)
        .unwrap()
}

/// A state with moderate angles (middle angle at least 0.5 rad from singular) and rates.
fn random_state(rng: &mut ChaCha8Rng, seq: EulerSequence) -> State {
    let mut q = State::from_fn(|i, _| rng.random_range(-1.0..1.0) * if i < 6 { 0.8 } else { 1.5 });
    let centre = if seq.is_proper() {
        std::f64::consts::FRAC_PI_2
    } else {
        0.0
    };
    q[4] = centre + rng.random_range(-1.0..1.0);
    q
}

/// `[z_dot]` or `[z_next]` by the public f64 paths.
fn f64_map(sim: &Simulator, map: Map, z: &[f64], u: &[f64], wind: [f64; 3]) -> DVector<f64> {
    let q = State::from_column_slice(&z[..12]);
    let n = u.len();
    let motor = !sim.vehicle().motor.is_ideal();
    let speeds = motor.then(|| &z[12..12 + n]);
    match map {
        Map::Continuous => {
            let (qd, rates) = sim.derivative_with(&q, u, speeds, None, wind).unwrap();
            let mut out = qd.as_slice().to_vec();
            out.extend(rates.unwrap_or_default());
            DVector::from_vec(out)
        }
        Map::Step => {
            let input = HeldSpeeds::new(u, n).unwrap();
            let extras = Extras {
                rotor_speeds0: speeds,
                wind: if wind == [0.0; 3] {
                    Wind::Calm
                } else {
                    Wind::Constant(wind)
                },
            };
            let (qs, us) = if sim.has_effects(&extras) {
                sim.rollout_with(&q, &input, 1, &extras).unwrap()
            } else {
                (sim.rollout(&q, &input, 1).unwrap(), None)
            };
            let mut out = qs[12..24].to_vec();
            if let Some(us) = us {
                out.extend_from_slice(&us[n..2 * n]);
            }
            DVector::from_vec(out)
        }
    }
}

/// Fourth-order central differences of `f64_map` in `[z, u]`.
fn differences(sim: &Simulator, map: Map, z: &[f64], u: &[f64], wind: [f64; 3]) -> DMatrix<f64> {
    let (nz, n) = (z.len(), u.len());
    let mut jac = DMatrix::zeros(nz, nz + n);
    for j in 0..nz + n {
        let x0 = if j < nz { z[j] } else { u[j - nz] };
        let h = 1e-3 * x0.abs().max(1.0);
        let at = |d: f64| {
            let (mut zz, mut uu) = (z.to_vec(), u.to_vec());
            if j < nz {
                zz[j] = x0 + d;
            } else {
                uu[j - nz] = x0 + d;
            }
            f64_map(sim, map, &zz, &uu, wind)
        };
        let col = (at(-2.0 * h) - at(2.0 * h) + (at(h) - at(-h)) * 8.0) / (12.0 * h);
        jac.set_column(j, &col);
    }
    jac
}

/// Every entry within `tol` of the reference, relative to the largest entry of its row
/// (rows mix units: m/s, rad/s^2, ...).
fn assert_close(ad: &DMatrix<f64>, fd: &DMatrix<f64>, tol: f64, what: &str) {
    for i in 0..ad.nrows() {
        let scale = fd.row(i).amax().max(ad.row(i).amax()).max(1e-300);
        for j in 0..ad.ncols() {
            let err = (ad[(i, j)] - fd[(i, j)]).abs() / scale;
            assert!(
                err <= tol,
                "{what}: entry ({i}, {j}): AD {} vs differences {} (relative {err:e})",
                ad[(i, j)],
                fd[(i, j)]
            );
        }
    }
}

fn ab(lin_a: &DMatrix<f64>, lin_b: &DMatrix<f64>) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(lin_a.nrows(), lin_a.ncols() + lin_b.ncols());
    m.columns_mut(0, lin_a.ncols()).copy_from(lin_a);
    m.columns_mut(lin_a.ncols(), lin_b.ncols()).copy_from(lin_b);
    m
}

#[test]
fn jacobians_match_central_differences_everywhere() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut worst: f64 = 0.0;
    let seqs = [
        EulerSequence::Zyx,
        EulerSequence::Xzy,
        EulerSequence::Zxz,
        EulerSequence::Yxy,
    ];
    for (layout_name, effects) in [
        ("quad_plus", false),
        ("quad_x", true),
        ("hexa_x", true),
        ("octo_x", false),
    ] {
        let v = vehicle(layout_name, effects);
        let n = v.rotors.len();
        let hover = (v.mass * v.gravity / (n as f64 * v.k_thrust)).sqrt();
        for model in ModelKind::EVERY {
            for (k, seq) in seqs.into_iter().enumerate() {
                let scheme = Scheme::ALL[(k + layout_name.len()) % 5];
                let s = sim(&v, model, seq, scheme);
                let q = random_state(&mut rng, seq);
                let u: Vec<f64> = (0..n).map(|_| hover * rng.random_range(0.8..1.2)).collect();
                let speeds: Vec<f64> = (0..n).map(|_| hover * rng.random_range(0.8..1.2)).collect();
                let wind = if effects { [1.5, -0.7, 0.3] } else { [0.0; 3] };
                let mut z = q.as_slice().to_vec();
                if effects {
                    z.extend(&speeds);
                }
                for map in [Map::Continuous, Map::Step] {
                    if map == Map::Step && model == ModelKind::NewtonEulerQuat && effects {
                        // As rollouts: the quaternion model's effects path is not built.
                        assert!(step_jacobian(&s, &q, &u, Some(&speeds), Some(wind)).is_err());
                        continue;
                    }
                    let lin =
                        linearize(&s, map, &q, &u, effects.then_some(&speeds[..]), Some(wind))
                            .unwrap();
                    assert_eq!(lin.a.shape(), (state_dim(&s), state_dim(&s)));
                    // The value is the public f64 path's, bit for bit.
                    let value = f64_map(&s, map, &z, &u, wind);
                    assert_eq!(
                        lin.value, value,
                        "{model} {seq} {layout_name} {map:?}: value"
                    );
                    let fd = differences(&s, map, &z, &u, wind);
                    let what = format!("{model} {seq} {layout_name} {scheme} {map:?}");
                    let got = ab(&lin.a, &lin.b);
                    assert_close(&got, &fd, 1e-7, &what);
                    for i in 0..got.nrows() {
                        let scale = fd.row(i).amax().max(1e-300);
                        for j in 0..got.ncols() {
                            worst = worst.max((got[(i, j)] - fd[(i, j)]).abs() / scale);
                        }
                    }
                }
            }
        }
    }
    eprintln!("worst relative difference AD vs 4th-order central differences: {worst:e}");
}

#[test]
fn batched_equals_one_by_one() {
    let v = vehicle("quad_x", true);
    let s = sim(
        &v,
        ModelKind::RevisedEulerLagrange,
        EulerSequence::Zyx,
        Scheme::Ode4,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let batch = 7;
    let nz = state_dim(&s);
    let qs: Vec<f64> = (0..batch)
        .flat_map(|_| {
            random_state(&mut rng, EulerSequence::Zyx)
                .as_slice()
                .to_vec()
        })
        .collect();
    let us: Vec<f64> = (0..batch * 4)
        .map(|_| rng.random_range(400.0..550.0))
        .collect();
    let ws: Vec<f64> = (0..batch * 3)
        .map(|_| rng.random_range(-2.0..2.0))
        .collect();
    for map in [Map::Continuous, Map::Step] {
        let (mut val, mut a, mut b) = (
            vec![0.0; batch * nz],
            vec![0.0; batch * nz * nz],
            vec![0.0; batch * nz * 4],
        );
        jacobians(&s, map, &qs, &us, None, Some(&ws), &mut val, &mut a, &mut b).unwrap();
        for k in 0..batch {
            let q = State::from_column_slice(&qs[12 * k..12 * k + 12]);
            let w = [ws[3 * k], ws[3 * k + 1], ws[3 * k + 2]];
            let one = linearize(&s, map, &q, &us[4 * k..4 * k + 4], None, Some(w)).unwrap();
            assert_eq!(
                one.a,
                DMatrix::from_row_slice(nz, nz, &a[k * nz * nz..(k + 1) * nz * nz])
            );
            assert_eq!(
                one.b,
                DMatrix::from_row_slice(nz, 4, &b[k * nz * 4..(k + 1) * nz * 4])
            );
        }
    }
}

#[test]
fn bad_input_is_named() {
    let v = vehicle("quad_plus", false);
    let s = sim(&v, ModelKind::NewtonEuler, EulerSequence::Zyx, Scheme::Ode3);
    let msg = |r: fastrotor_dynamics::Result<_>| format!("{}", r.expect_err("an error"));
    let q = State::zeros();
    assert!(msg(jacobian(&s, &q, &[470.0; 3], None, None)).contains("u"));
    assert!(msg(jacobian(&s, &q, &[470.0, -1.0, 470.0, 470.0], None, None)).contains("u[0, 1]"));
    assert!(msg(jacobian(&s, &q, &[470.0; 4], Some(&[470.0; 4]), None)).contains("rotor_speeds"));
    assert!(msg(jacobian(
        &s,
        &q,
        &[470.0; 4],
        None,
        Some([f64::NAN, 0.0, 0.0])
    ))
    .contains("wind[0]"));
    let mut bad = q;
    bad[7] = f64::INFINITY;
    assert!(msg(jacobian(&s, &bad, &[470.0; 4], None, None)).contains("q[0, 7]"));
    // At the singularity N-E's canonical dynamics are undefined: an error, not NaN.
    let mut sing = q;
    sing[4] = std::f64::consts::FRAC_PI_2;
    sing[9] = 0.3;
    assert!(msg(jacobian(&s, &sing, &[470.0; 4], None, None)).contains("singularity"));
}

/// `J_R^-1 (I - W^T)` at `eta` for the paper vehicle.
fn el_minus_rel_map(seq: EulerSequence, j: &Matrix3<f64>, eta: &Vector3<f64>) -> Matrix3<f64> {
    let w = seq.w_matrix(eta);
    let j_r = w.transpose() * j * w;
    j_r.try_inverse().unwrap() * (Matrix3::identity() - w.transpose())
}

#[test]
fn el_and_rel_coincide_at_hover_and_part_as_j_r_inverse_i_minus_w_t() {
    let v = Vehicle::paper();
    let u0 = v.hover_speed();
    let body = v.body().unwrap();
    let seq = EulerSequence::Zyx;
    let el = sim(&v, ModelKind::EulerLagrange, seq, Scheme::Ode3);
    let rel = sim(&v, ModelKind::RevisedEulerLagrange, seq, Scheme::Ode3);
    let u = [u0 * 1.01, u0 * 0.98, u0 * 1.02, u0 * 0.99];
    // At hover (eta = 0, W = I) the two linearizations are the same.
    let (a, b) = (
        jacobian(&el, &State::zeros(), &[u0; 4], None, None).unwrap(),
        jacobian(&rel, &State::zeros(), &[u0; 4], None, None).unwrap(),
    );
    // (to rounding: 1e-14 of the largest entry)
    assert!(
        (&a.a - &b.a).amax() <= 1e-14 * a.a.amax(),
        "{}",
        &a.a - &b.a
    );
    assert!(
        (&a.b - &b.b).amax() <= 1e-14 * a.b.amax(),
        "{}",
        &a.b - &b.b
    );
    // Tilted: B_el - B_rel = J_R^-1 (I - W^T) dM/du on the eta_ddot rows, where dM/du is the
    // mixer's 2 u_i (k r_y, -k r_x, -b s_i); the difference grows with the tilt.
    let alloc = el.mixer().matrix();
    let mut previous = 0.0;
    for tilt in [0.0, 0.1, 0.2, 0.4, 0.8] {
        let mut q = State::zeros();
        q[3] = tilt;
        q[4] = -0.5 * tilt;
        let (le, lr) = (
            jacobian(&el, &q, &u, None, None).unwrap(),
            jacobian(&rel, &q, &u, None, None).unwrap(),
        );
        let d_b = &le.b - &lr.b;
        let eta = Vector3::new(q[3], q[4], q[5]);
        let map = el_minus_rel_map(seq, &body.inertia, &eta);
        for i in 0..4 {
            let dm = Vector3::new(alloc[i][1], alloc[i][2], alloc[i][3]) * (2.0 * u[i]);
            let predicted = map * dm;
            for r in 0..3 {
                let got = d_b[(9 + r, i)];
                assert!(
                    (got - predicted[r]).abs() <= 1e-9 * (1.0 + predicted.amax()),
                    "tilt {tilt}: rotor {i} row {r}: {got} vs {}",
                    predicted[r]
                );
            }
        }
        // The other rows do not depend on the torque model.
        assert_eq!(d_b.rows(0, 9).amax(), 0.0);
        let size = d_b.amax();
        assert!(
            tilt == 0.0 && size == 0.0 || size > previous,
            "tilt {tilt}: {size} after {previous}"
        );
        previous = size;
        // And A's eta_ddot rows differ by J_R^-1 (I - W^T) dM/dq = 0 in the velocity columns
        // at eta_dot = 0 with the gyroscopic torque off? No: with it on, dM/d eta_dot =
        // Jr Omega_r (...) W; both models see the same M, so the difference of A's
        // eta_dot columns is J_R^-1 (I - W^T) dM/d eta_dot.
        let w = seq.w_matrix(&eta);
        let spin: f64 = (0..4).map(|i| v.rotors[i].spin * u[i]).sum();
        let jr = v.rotor_inertia * spin;
        // M_g = -Jr Omega_r (omega_y, -omega_x, 0), omega = W eta_dot.
        let dmg_domega = Matrix3::new(0.0, -jr, 0.0, jr, 0.0, 0.0, 0.0, 0.0, 0.0);
        let predicted = map * dmg_domega * w;
        let got = (&le.a - &lr.a).fixed_view::<3, 3>(9, 9).into_owned();
        assert!(
            (got - predicted).amax() <= 1e-9 * (1.0 + predicted.amax()),
            "tilt {tilt}: {got} vs {predicted}"
        );
    }
}

/// The step Jacobian is the product rule through the tableau: with stage states
/// `z_i = z + h sum_j a_ij k_j`, `K_i = A(z_i) (I + h sum_j a_ij K_j)`,
/// `L_i = A(z_i) h sum_j a_ij L_j + B(z_i)`, then `A_d = I + h sum b_i K_i`,
/// `B_d = h sum b_i L_i` (E-L and r-E-L, whose native coordinates are `q`; with motors too).
#[test]
fn step_jacobian_is_the_product_rule_through_the_tableau() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for effects in [false, true] {
        let v = vehicle("quad_x", effects);
        for model in [ModelKind::EulerLagrange, ModelKind::RevisedEulerLagrange] {
            for scheme in Scheme::ALL {
                let s = sim(&v, model, EulerSequence::Zyx, scheme);
                let tab = scheme.tableau();
                let h = s.config().dt;
                let q = random_state(&mut rng, EulerSequence::Zyx);
                let u: Vec<f64> = (0..4).map(|_| rng.random_range(420.0..520.0)).collect();
                let speeds: Vec<f64> = (0..4).map(|_| rng.random_range(420.0..520.0)).collect();
                let wind = [0.5, 0.2, -0.1];
                let mut z = q.as_slice().to_vec();
                if effects {
                    z.extend(&speeds);
                }
                let nz = z.len();
                let z = DVector::from_vec(z);
                let mut ks: Vec<DVector<f64>> = Vec::new();
                let mut kz: Vec<DMatrix<f64>> = Vec::new();
                let mut ku: Vec<DMatrix<f64>> = Vec::new();
                for i in 0..tab.stages {
                    let mut zi = z.clone();
                    let mut dz = DMatrix::identity(nz, nz);
                    let mut du = DMatrix::zeros(nz, 4);
                    for j in 0..i {
                        zi += &ks[j] * (h * tab.a[i][j]);
                        dz += &kz[j] * (h * tab.a[i][j]);
                        du += &ku[j] * (h * tab.a[i][j]);
                    }
                    let qi = State::from_column_slice(&zi.as_slice()[..12]);
                    let si = effects.then(|| zi.as_slice()[12..].to_vec());
                    let lin = jacobian(&s, &qi, &u, si.as_deref(), Some(wind)).unwrap();
                    ks.push(lin.value.clone());
                    kz.push(&lin.a * dz);
                    ku.push(&lin.a * du + &lin.b);
                }
                let mut a_d = DMatrix::identity(nz, nz);
                let mut b_d = DMatrix::zeros(nz, 4);
                for i in 0..tab.stages {
                    a_d += &kz[i] * (h * tab.b[i]);
                    b_d += &ku[i] * (h * tab.b[i]);
                }
                let lin =
                    step_jacobian(&s, &q, &u, effects.then_some(&speeds[..]), Some(wind)).unwrap();
                let what = format!("{model} {scheme} effects {effects}");
                assert_close(&lin.a, &a_d, 1e-12, &what);
                assert_close(&lin.b, &b_d, 1e-12, &what);
            }
        }
    }
}

mod trim {
    use super::*;
    use fastrotor_dynamics::trim::trim;
    use fastrotor_dynamics::Rotor;

    /// Flies `steps` steps held at the trim and returns the final state.
    fn fly(s: &Simulator, q: &State, u: &[f64], steps: usize) -> State {
        let cmd: Vec<f64> = (0..steps).flat_map(|_| u.to_vec()).collect();
        let input = HeldSpeeds::new(&cmd, u.len()).unwrap();
        let extras = Extras {
            rotor_speeds0: (!s.vehicle().motor.is_ideal()).then_some(u),
            wind: Wind::Calm,
        };
        let out = if s.has_effects(&extras) {
            s.rollout_with(q, &input, steps, &extras).unwrap().0
        } else {
            s.rollout(q, &input, steps).unwrap()
        };
        State::from_column_slice(&out[12 * steps..12 * steps + 12])
    }

    #[test]
    fn hover_climb_and_turn_are_steady() {
        for model in ModelKind::EVERY {
            for (layout_name, effects) in [("quad_plus", false), ("quad_x", true), ("hexa_x", true)]
            {
                let v = vehicle(layout_name, effects);
                let s = sim(&v, model, EulerSequence::Zyx, Scheme::Ode4);
                for (velocity, yaw_rate) in [
                    ([0.0; 3], 0.0),
                    ([0.0, 0.0, 2.0], 0.0),
                    ([3.0, 1.0, 0.5], 0.0),
                    ([4.0, 0.0, 0.0], 0.5),
                ] {
                    let what = format!("{model} {layout_name} {velocity:?} {yaw_rate}");
                    let t = trim(&s, velocity, yaw_rate, [0.0; 3])
                        .unwrap_or_else(|e| panic!("{what}: {e}"));
                    assert!(t.residual <= 1e-10, "{what}");
                    // The trim's own equations: p_ddot = r e3 x v, eta_ddot = 0.
                    let lin = jacobian(
                        &s,
                        &t.q,
                        &t.rotor_speeds,
                        (!v.motor.is_ideal()).then_some(&t.rotor_speeds[..]),
                        None,
                    )
                    .unwrap();
                    let expect = [-yaw_rate * velocity[1], yaw_rate * velocity[0], 0.0];
                    for (i, e) in expect.iter().enumerate() {
                        assert!((lin.value[6 + i] - e).abs() < 1e-9, "{what}: {}", lin.value);
                        assert!(lin.value[9 + i].abs() < 1e-9, "{what}: {}", lin.value);
                    }
                    if model == ModelKind::NewtonEulerQuat && effects {
                        continue; // its effects rollouts are not built
                    }
                    // Flown for 2 s: the speed, the tilt and the yaw rate stay (to integration error).
                    let end = fly(&s, &t.q, &t.rotor_speeds, 200);
                    let speed = |q: &State| q.fixed_rows::<3>(6).norm();
                    assert!((speed(&end) - speed(&t.q)).abs() < 1e-6, "{what}: {end}");
                    assert!(
                        (end[3] - t.q[3]).abs() < 1e-6 && (end[4] - t.q[4]).abs() < 1e-6,
                        "{what}: {end}"
                    );
                    assert!((end[11] - yaw_rate).abs() < 1e-6, "{what}: {end}");
                    if velocity == [0.0; 3] {
                        assert!(end.fixed_rows::<3>(0).norm() < 1e-6, "{what}: {end}");
                    }
                }
            }
        }
    }

    #[test]
    fn drag_tilts_into_the_flight_and_costs_thrust() {
        let v = vehicle("quad_x", true);
        let s = sim(
            &v,
            ModelKind::RevisedEulerLagrange,
            EulerSequence::Zyx,
            Scheme::Ode3,
        );
        let hover = trim(&s, [0.0; 3], 0.0, [0.0; 3]).unwrap();
        let fast = trim(&s, [5.0, 0.0, 0.0], 0.0, [0.0; 3]).unwrap();
        // Forward flight against drag: nose down (positive pitch for zyx about body y tilts
        // the thrust forward), more thrust.
        assert!(fast.q[4] > 0.01, "{}", fast.q);
        let thrust = |u: &[f64]| u.iter().map(|x| x * x).sum::<f64>();
        assert!(thrust(&fast.rotor_speeds) > thrust(&hover.rotor_speeds));
    }

    #[test]
    fn impossible_conditions_are_clear_errors() {
        let v = vehicle("quad_x", true);
        let s = sim(&v, ModelKind::NewtonEuler, EulerSequence::Zyx, Scheme::Ode3);
        // Climbing at 200 m/s against the drag needs more than the motors' 900 rad/s.
        let e = trim(&s, [0.0, 0.0, 200.0], 0.0, [0.0; 3])
            .unwrap_err()
            .to_string();
        assert!(e.contains("velocity") && e.contains("900"), "{e}");
        let e = trim(&s, [f64::NAN, 0.0, 0.0], 0.0, [0.0; 3])
            .unwrap_err()
            .to_string();
        assert!(e.contains("velocity[0]"), "{e}");
        let mut skew = v.clone();
        skew.drag.linear = [0.05, 0.06, 0.08];
        let e = trim(
            &sim(
                &skew,
                ModelKind::NewtonEuler,
                EulerSequence::Zyx,
                Scheme::Ode3,
            ),
            [1.0, 0.0, 0.0],
            0.3,
            [0.0; 3],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("heading"), "{e}");
        let xyz = sim(&v, ModelKind::NewtonEuler, EulerSequence::Xyz, Scheme::Ode3);
        let e = trim(&xyz, [1.0, 0.0, 0.0], 0.3, [0.0; 3])
            .unwrap_err()
            .to_string();
        assert!(e.contains("yaw_rate"), "{e}");
        // Rotors on one line: no moment about that line, a singular allocation.
        let mut line = Vehicle::paper();
        line.rotors = (0..4)
            .map(|i| Rotor {
                position: Vector3::new(-0.3 + 0.2 * i as f64, 0.0, 0.0),
                spin: if i % 2 == 0 { 1.0 } else { -1.0 },
            })
            .collect();
        let s = sim(
            &line,
            ModelKind::NewtonEuler,
            EulerSequence::Zyx,
            Scheme::Ode3,
        );
        let e = trim(&s, [0.0; 3], 0.0, [0.0; 3]).unwrap_err().to_string();
        assert!(e.contains("allocation") && e.contains("rank 3"), "{e}");
    }
}
