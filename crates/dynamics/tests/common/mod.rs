//! Test helpers shared by the integration tests (`mod common;`) and by the crate's own unit tests
//! (included with `#[path]`): random states, random vehicles, a relative comparison.
//!
//! Every helper draws from the generator in a fixed order, so a test seeded with the same value
//! sees the same data whichever file it lives in.

// Each test binary uses some of the helpers.
#![allow(dead_code)]

use fastrotor_dynamics::nalgebra::{Matrix3, UnitQuaternion, Vector3, Vector4};
use fastrotor_dynamics::{EulerSequence, Rotor, State, Vehicle};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// A state with every component uniform in `(-half_width, half_width)`, drawn in index order.
pub fn uniform_state(rng: &mut ChaCha8Rng, half_width: f64) -> State {
    State::from_fn(|_, _| rng.random_range(-half_width..half_width))
}

/// [`uniform_state`] with half-width 2, then the middle angle redrawn within 1.2 rad of its
/// regular centre (0 for Tait-Bryan, `pi/2` for proper Euler), so at least 0.37 rad from its
/// singular value.
pub fn near_centre_state(rng: &mut ChaCha8Rng, seq: EulerSequence) -> State {
    let mut q = uniform_state(rng, 2.0);
    let centre = if seq.is_proper() {
        std::f64::consts::FRAC_PI_2
    } else {
        0.0
    };
    q[4] = centre + rng.random_range(-1.2..1.2);
    q
}

/// A state anywhere (positions within 10 m, every angle on the whole circle, velocities within
/// 5 m/s, angle rates within 3 rad/s) whose middle angle is at least `margin` (rad) from its
/// singular value.
pub fn state_away_from_singularity(rng: &mut ChaCha8Rng, seq: EulerSequence, margin: f64) -> State {
    let tau = std::f64::consts::TAU;
    let eta2 = loop {
        let e = rng.random_range(-tau..tau);
        if seq.singularity_measure(e).abs() >= margin.sin() {
            break e;
        }
    };
    let mut q = State::zeros();
    for i in 0..3 {
        q[i] = rng.random_range(-10.0..10.0);
        q[6 + i] = rng.random_range(-5.0..5.0);
        q[9 + i] = rng.random_range(-3.0..3.0);
    }
    q[3] = rng.random_range(-tau..tau);
    q[4] = eta2;
    q[5] = rng.random_range(-tau..tau);
    q
}

/// A flyable multirotor: 3-8 rotors on arms of 0.1-0.4 m at nearly even azimuths, alternating
/// spins, a random symmetric positive-definite inertia and random parameters.
pub fn random_vehicle(rng: &mut ChaCha8Rng) -> Vehicle {
    let a = Matrix3::from_fn(|_, _| rng.random_range(-0.3..0.3));
    let inertia = (a * a.transpose() + Matrix3::identity()) * rng.random_range(0.005..0.03);
    let n = rng.random_range(3..9);
    let rotors = (0..n)
        .map(|i| {
            let az = i as f64 * std::f64::consts::TAU / n as f64 + rng.random_range(-0.2..0.2);
            let arm = rng.random_range(0.1..0.4);
            Rotor::new(
                Vector3::new(
                    arm * az.cos(),
                    arm * az.sin(),
                    rng.random_range(-0.05..0.05),
                ),
                if i % 2 == 0 { 1.0 } else { -1.0 },
            )
        })
        .collect();
    Vehicle {
        mass: rng.random_range(0.3..3.0),
        inertia,
        rotors,
        k_thrust: rng.random_range(1e-6..2e-5),
        k_drag: rng.random_range(1e-8..5e-7),
        rotor_inertia: rng.random_range(1e-5..1e-4),
        gravity: 9.81,
        motor: Default::default(),
        drag: Default::default(),
        gyroscopic_sum: Default::default(),
    }
}

/// [`random_vehicle`] drawn until it has `n` rotors.
pub fn random_vehicle_with(rng: &mut ChaCha8Rng, n: usize) -> Vehicle {
    loop {
        let v = random_vehicle(rng);
        if v.n_rotors() == n {
            return v;
        }
    }
}

/// `J = Q diag(d) Q^T`, `Q` a random rotation, `d` in `[scale, 2 scale]`; exactly symmetric.
pub fn random_spd(rng: &mut ChaCha8Rng, scale: f64) -> Matrix3<f64> {
    let v = Vector4::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let q = UnitQuaternion::from_quaternion(v.into())
        .to_rotation_matrix()
        .into_inner();
    let d = Vector3::from_fn(|_, _| scale * rng.random_range(1.0..2.0));
    let j = q * Matrix3::from_diagonal(&d) * q.transpose();
    (j + j.transpose()) * 0.5
}

/// Any rigid body with rotors: 3-8 rotors at random distinct positions with random spins, a
/// non-diagonal inertia ([`random_spd`]) and random parameters (validated).
pub fn random_skewed_vehicle(rng: &mut ChaCha8Rng) -> Vehicle {
    let n = rng.random_range(3..=8usize);
    let mut rotors: Vec<Rotor> = Vec::new();
    while rotors.len() < n {
        let p = Vector3::new(
            rng.random_range(-0.4..0.4),
            rng.random_range(-0.4..0.4),
            rng.random_range(-0.1..0.1),
        );
        if rotors.iter().all(|r| (r.position - p).norm() > 0.02) {
            let spin = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            rotors.push(Rotor::new(p, spin));
        }
    }
    let scale = rng.random_range(0.005..0.05);
    let v = Vehicle {
        mass: rng.random_range(0.3..3.0),
        inertia: random_spd(rng, scale),
        rotors,
        k_thrust: rng.random_range(1e-6..2e-5),
        k_drag: rng.random_range(0.0..5e-7),
        rotor_inertia: rng.random_range(1e-6..1e-4),
        gravity: 9.81,
        motor: Default::default(),
        drag: Default::default(),
        gyroscopic_sum: Default::default(),
    };
    let off_diagonal = (v.inertia - Matrix3::from_diagonal(&v.inertia.diagonal())).amax();
    assert!(
        off_diagonal > 1e-4 * v.inertia.amax(),
        "inertia must not be diagonal"
    );
    v.validate().unwrap();
    v
}

/// Asserts `max |a - b| <= rel (1 + max |b|)` (`b` the reference) and returns
/// `max |a - b| / (1 + max |b|)`; `what` names the case in the failure message.
pub fn assert_close(a: &[f64], b: &[f64], rel: f64, what: &str) -> f64 {
    assert_eq!(a.len(), b.len(), "{what}: lengths differ");
    let scale = 1.0 + b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let worst = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f64, f64::max);
    assert!(
        worst <= rel * scale,
        "{what}: max difference {worst:e} > {rel:e} * {scale:e}"
    );
    worst / scale
}
