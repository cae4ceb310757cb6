//! Vehicle parameters, rotor layouts and presets (docs/design.md sections 2 and 5).
//!
//! Rotor `i` sits at `r_i` (body frame) and spins with `s_i = +1` when its angular velocity
//! points along `+z_body` (counter-clockwise seen from above), `-1` otherwise. Its speed is
//! `u_i >= 0` rad/s. Thrust and moments:
//!
//! ```text
//! f_i = k u_i^2                        (along +z_body)
//! T   = sum f_i
//! M   = sum r_i x (f_i e3) - b sum s_i u_i^2 e3
//! ```

use nalgebra::{Matrix3, Vector3};

use crate::effects::{Drag, Motor};
use crate::error::{Error, Result, G};
use crate::lanes::Lane;
use crate::models::{c, Real};

/// The magnitudes a vehicle's positive parameters may have (mass, k_thrust, the principal
/// moments of inertia, a non-zero k_drag, rotor_inertia or gravity), SI: wide
/// enough for any vehicle, narrow enough that the models' products and quotients of a few of
/// them (e.g. `k u^2 / m`, `J^-1 tau`) stay finite and normal in double precision.
pub const PHYSICAL_RANGE: std::ops::RangeInclusive<f64> = 1e-30..=1e30;

/// The largest rotor coordinate, m (a kilometre: past any multirotor, and far from the
/// magnitudes where the rotors' distinctness test would overflow).
pub const MAX_ARM: f64 = 1e3;

/// One rotor: where it is and which way it spins.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotor {
    /// Rotor hub position in the body frame, m.
    pub position: Vector3<f64>,
    /// `+1.0` for a rotor spinning counter-clockwise seen from above (angular velocity along
    /// `+z_body`), `-1.0` for clockwise.
    pub spin: f64,
}

impl Rotor {
    /// A rotor at `position` (m, body frame) with `spin` `+1.0` or `-1.0`.
    pub fn new(position: Vector3<f64>, spin: f64) -> Self {
        Self { position, spin }
    }
}

/// Which rotor-speed sum drives the gyroscopic torque (docs/design.md sections 2 and 7).
///
/// ```text
/// Signed:    M_g = -Jr (omega x e3) sum s_i u_i,   M_a = -Jr (sum s_i u_dot_i) e3
/// Unsigned:  M_g = -Jr (omega x e3) sum u_i,       M_a = -Jr (sum u_dot_i) e3
/// ```
///
/// `Signed` is the physics (the default, DESIGN.md section 2): each rotor's angular momentum
/// points along its spin, so counter-rotating rotors cancel. `Unsigned` is the non-default
/// variant for testing what the paper's published numbers imply: every rotor's angular momentum
/// points along `+z_body` (all rotors spinning counter-clockwise for the gyroscopic term) while
/// the yaw drag torque `-b s_i u_i^2` keeps each rotor's spin. The rotor-acceleration reaction
/// `M_a` (when switched on) is the rate of the same angular momentum `Jr Omega_r e3`, so it
/// takes the same sum: the MuJoCo plant with every hinge spinning one way has exactly these two
/// torques. The switch acts where the mixer's spin column is formed (`RotorColumn::of`), so
/// every model, the fast kernels and the closed loop see it from that one place.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum GyroscopicSum {
    /// `Omega_r = sum s_i u_i` (physics; default).
    #[default]
    Signed,
    /// `Omega_r = sum u_i` (the rotor momenta adding; the paper-hypothesis variant).
    Unsigned,
}

impl GyroscopicSum {
    /// Both, in the order `signed`, `unsigned`.
    pub const ALL: [GyroscopicSum; 2] = [Self::Signed, Self::Unsigned];

    /// `"signed"` or `"unsigned"`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Signed => "signed",
            Self::Unsigned => "unsigned",
        }
    }

    /// Rotor `spin`'s sign in `Omega_r`: the spin itself (signed) or `+1` (unsigned).
    pub const fn sign(self, spin: f64) -> f64 {
        match self {
            Self::Signed => spin,
            Self::Unsigned => 1.0,
        }
    }
}

impl std::fmt::Display for GyroscopicSum {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for GyroscopicSum {
    type Err = Error;
    /// `"signed"` or `"unsigned"` (case-insensitive).
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|g| s.eq_ignore_ascii_case(g.name()))
            .ok_or_else(|| {
                Error::invalid(
                    "gyroscopic_sum",
                    "'signed' (sum s_i u_i, the default) or 'unsigned' (sum u_i)",
                    format!("{s:?}"),
                )
            })
    }
}

/// A multirotor: rigid-body and rotor parameters.
///
/// Build one with [`Vehicle::paper`], [`Vehicle::luukkonen`] or by filling the fields, then call
/// [`Vehicle::validate`] (every rollout does).
#[derive(Clone, Debug, PartialEq)]
pub struct Vehicle {
    /// Total mass `m`, kg.
    pub mass: f64,
    /// Inertia `J` about the centre of mass in body axes (symmetric positive-definite), kg m^2.
    pub inertia: Matrix3<f64>,
    /// The rotors, in the order rotor speeds are given.
    pub rotors: Vec<Rotor>,
    /// Thrust coefficient `k` (`f_i = k u_i^2`), N s^2.
    pub k_thrust: f64,
    /// Drag-torque coefficient `b` (`|tau_i| = b u_i^2`), N m s^2.
    pub k_drag: f64,
    /// Rotor inertia about its spin axis `Jr`, kg m^2.
    pub rotor_inertia: f64,
    /// Gravitational acceleration `g` (world `-z`), m/s^2.
    pub gravity: f64,
    /// The rotors' first-order motor (default ideal: the speed is the command).
    pub motor: Motor,
    /// Rotor and frame drag coefficients (default zero: no drag).
    pub drag: Drag,
    /// The rotor-speed sum of the gyroscopic torque (default [`GyroscopicSum::Signed`]).
    pub gyroscopic_sum: GyroscopicSum,
}

/// Default spins of the layout builders: alternating `+1, -1, +1, ...`.
pub fn alternating_spins(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
        .collect()
}

fn ring(n: usize, arm: f64, first_azimuth: f64, spins: &[f64]) -> Result<Vec<Rotor>> {
    if !(arm.is_finite() && arm > 0.0) {
        return Err(Error::invalid("arm_length", "a finite number > 0 (m)", arm));
    }
    if spins.len() != n {
        return Err(Error::shape(
            "spins",
            format!("({n},)"),
            format!("({},)", spins.len()),
        ));
    }
    let step = std::f64::consts::TAU / n as f64;
    Ok(spins
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            // Numbered clockwise seen from above, as Luukkonen's quad "plus".
            let az = first_azimuth - step * i as f64;
            Rotor::new(Vector3::new(arm * az.cos(), arm * az.sin(), 0.0), s)
        })
        .collect())
}

/// Rotor layout builders. Rotors are numbered clockwise seen from above (the numbering of
/// Luukkonen 2011 for the quad plus); spins are given per rotor (`+1` counter-clockwise).
pub mod layout {
    use super::*;

    /// Quad "plus": rotor 1 on `+x`, then `-y`, `-x`, `+y`, i.e. positions
    /// `(l,0,0), (0,-l,0), (-l,0,0), (0,l,0)` (docs/design.md section 2). Luukkonen's spins are
    /// `[1, -1, 1, -1]`.
    pub fn quad_plus(arm: f64, spins: &[f64]) -> Result<Vec<Rotor>> {
        ring(4, arm, 0.0, spins)
    }

    /// Quad "X": rotor 1 front-left at azimuth 45 deg, then clockwise every 90 deg.
    pub fn quad_x(arm: f64, spins: &[f64]) -> Result<Vec<Rotor>> {
        ring(4, arm, std::f64::consts::FRAC_PI_4, spins)
    }

    /// Hexa "X": rotor 1 at azimuth 30 deg, then clockwise every 60 deg.
    pub fn hexa_x(arm: f64, spins: &[f64]) -> Result<Vec<Rotor>> {
        ring(6, arm, std::f64::consts::PI / 6.0, spins)
    }

    /// Octo "X": rotor 1 at azimuth 22.5 deg, then clockwise every 45 deg.
    pub fn octo_x(arm: f64, spins: &[f64]) -> Result<Vec<Rotor>> {
        ring(8, arm, std::f64::consts::PI / 8.0, spins)
    }

    /// The names [`by_name`] accepts, in the order of the functions above.
    pub const NAMES: [&str; 4] = ["quad_plus", "quad_x", "hexa_x", "octo_x"];

    /// The layout `kind` (one of [`NAMES`]) with arm length `arm` (m) and `spins` (default
    /// [`alternating_spins`]).
    ///
    /// ```
    /// use fastrotor_dynamics::layout;
    /// let rotors = layout::by_name("hexa_x", 0.2, None).unwrap();
    /// assert_eq!(rotors.len(), 6);
    /// assert_eq!(rotors, layout::hexa_x(0.2, &[1.0, -1.0, 1.0, -1.0, 1.0, -1.0]).unwrap());
    /// assert!(layout::by_name("tri", 0.2, None).is_err());
    /// ```
    pub fn by_name(kind: &str, arm: f64, spins: Option<&[f64]>) -> Result<Vec<Rotor>> {
        type Build = fn(f64, &[f64]) -> Result<Vec<Rotor>>;
        let (n, build): (usize, Build) = match kind {
            "quad_plus" => (4, quad_plus),
            "quad_x" => (4, quad_x),
            "hexa_x" => (6, hexa_x),
            "octo_x" => (8, octo_x),
            other => {
                return Err(Error::invalid(
                    "kind",
                    "a layout, one of 'quad_plus', 'quad_x', 'hexa_x', 'octo_x'",
                    format!("{other:?}"),
                ))
            }
        };
        match spins {
            Some(s) => build(arm, s),
            None => build(arm, &alternating_spins(n)),
        }
    }
}

impl Vehicle {
    /// The `paper` preset: a **reconstruction** (the paper publishes no vehicle parameters).
    ///
    /// The paper's inputs hover at 476 rad/s (`m g = 4 k 476^2`). Airframe of the authors' group
    /// (Sonmez et al. 2025): m = 1.2 kg, J = diag(0.0131, 0.0131, 0.0234) kg m^2, l = 0.225 m,
    /// k = 1.2989e-5 N s^2, b = 0.0237 m * k = 3.0784e-7 N m s^2, Jr = 3.357e-5 kg m^2
    /// (Luukkonen's rotor inertia), g = 9.81 m/s^2, quad plus with spins (+1, -1, +1, -1).
    pub fn paper() -> Self {
        Self {
            mass: 1.2,
            inertia: Matrix3::from_diagonal(&Vector3::new(0.0131, 0.0131, 0.0234)),
            rotors: layout::quad_plus(0.225, &[1.0, -1.0, 1.0, -1.0]).expect("valid layout"),
            k_thrust: 1.2989e-5,
            k_drag: 3.0784e-7,
            rotor_inertia: 3.357e-5,
            gravity: 9.81,
            motor: Motor::default(),
            drag: Drag::default(),
            gyroscopic_sum: GyroscopicSum::Signed,
        }
    }

    /// The `luukkonen` preset (Luukkonen 2011, "Modelling and control of quadcopter"):
    /// m = 0.468 kg, l = 0.225 m, k = 2.980e-6 N s^2, b = 1.140e-7 N m s^2,
    /// Jr = 3.357e-5 kg m^2, J = diag(4.856e-3, 4.856e-3, 8.801e-3) kg m^2, g = 9.81 m/s^2,
    /// quad plus with spins (+1, -1, +1, -1).
    pub fn luukkonen() -> Self {
        Self {
            mass: 0.468,
            inertia: Matrix3::from_diagonal(&Vector3::new(4.856e-3, 4.856e-3, 8.801e-3)),
            rotors: layout::quad_plus(0.225, &[1.0, -1.0, 1.0, -1.0]).expect("valid layout"),
            k_thrust: 2.980e-6,
            k_drag: 1.140e-7,
            rotor_inertia: 3.357e-5,
            gravity: 9.81,
            motor: Motor::default(),
            drag: Drag::default(),
            gyroscopic_sum: GyroscopicSum::Signed,
        }
    }

    /// The `crazyflie` preset: RotorPy's Crazyflie 2.0 (Folk et al. 2023,
    /// `rotorpy/vehicles/crazyflie_params.py` at commit `ce0fac1`), whose rotor constants come
    /// from Foerster (2015), "System Identification of the Crazyflie 2.0 Nano Quadrocopter":
    /// m = 0.03 kg, J = diag(1.43e-5, 1.43e-5, 2.89e-5) kg m^2, quad X with arm 0.043 m,
    /// k = 2.3e-8 N s^2, b = 7.8e-10 N m s^2, motor tau_m = 0.005 s, speeds 0-2500 rad/s,
    /// parasitic drag (0.005, 0.005, 0.01) N s^2/m^2, rotor drag k_d = 1.02506e-6,
    /// k_z = 7.553e-7 N s^2/m. RotorPy's `rotor_directions` (1, -1, 1, -1) give the sign of
    /// each rotor's yaw reaction, so the spins here are (-1, 1, -1, 1). RotorPy models no rotor
    /// inertia: Jr = 0 (no gyroscopic torque). g = 9.81 m/s^2.
    pub fn crazyflie() -> Self {
        Self {
            mass: 0.03,
            inertia: Matrix3::from_diagonal(&Vector3::new(1.43e-5, 1.43e-5, 2.89e-5)),
            rotors: layout::quad_x(0.043, &[-1.0, 1.0, -1.0, 1.0]).expect("valid layout"),
            k_thrust: 2.3e-8,
            k_drag: 7.8e-10,
            rotor_inertia: 0.0,
            gravity: 9.81,
            motor: Motor {
                time_constant: 0.005,
                speed_min: 0.0,
                speed_max: 2500.0,
            },
            drag: Drag {
                linear: [0.0; 3],
                parasitic: [0.5e-2, 0.5e-2, 1e-2],
                rotor: [10.2506e-7, 7.553e-7],
            },
            gyroscopic_sum: GyroscopicSum::Signed,
        }
    }

    /// The `hummingbird` preset: RotorPy's AscTec Hummingbird (Folk et al. 2023,
    /// `rotorpy/vehicles/hummingbird_params.py` at commit `ce0fac1`): m = 0.5 kg,
    /// J = diag(3.65e-3, 3.68e-3, 7.03e-3) kg m^2, quad X with arm 0.17 m, k = 5.57e-6 N s^2,
    /// b = 1.36e-7 N m s^2, motor tau_m = 0.005 s, speeds 0-1500 rad/s, parasitic drag
    /// (0.005, 0.005, 0.01) N s^2/m^2, rotor drag k_d = 1.19e-4, k_z = 2.32e-4 N s^2/m; spins
    /// (-1, 1, -1, 1) and Jr = 0 as for [`Vehicle::crazyflie`]. g = 9.81 m/s^2.
    pub fn hummingbird() -> Self {
        Self {
            mass: 0.5,
            inertia: Matrix3::from_diagonal(&Vector3::new(3.65e-3, 3.68e-3, 7.03e-3)),
            rotors: layout::quad_x(0.17, &[-1.0, 1.0, -1.0, 1.0]).expect("valid layout"),
            k_thrust: 5.57e-6,
            k_drag: 1.36e-7,
            rotor_inertia: 0.0,
            gravity: 9.81,
            motor: Motor {
                time_constant: 0.005,
                speed_min: 0.0,
                speed_max: 1500.0,
            },
            drag: Drag {
                linear: [0.0; 3],
                parasitic: [0.5e-2, 0.5e-2, 1e-2],
                rotor: [1.19e-4, 2.32e-4],
            },
            gyroscopic_sum: GyroscopicSum::Signed,
        }
    }

    /// The names [`Vehicle::preset`] accepts.
    pub const PRESETS: [&str; 4] = ["paper", "luukkonen", "crazyflie", "hummingbird"];

    /// A preset by name: `"paper"`, `"luukkonen"`, `"crazyflie"` or `"hummingbird"`.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(Self::paper()),
            "luukkonen" => Ok(Self::luukkonen()),
            "crazyflie" => Ok(Self::crazyflie()),
            "hummingbird" => Ok(Self::hummingbird()),
            other => Err(Error::invalid(
                "preset",
                "one of 'paper', 'luukkonen', 'crazyflie', 'hummingbird'",
                format!("{other:?}"),
            )),
        }
    }

    /// Number of rotors.
    pub fn n_rotors(&self) -> usize {
        self.rotors.len()
    }

    /// The speed (rad/s) at which every rotor spinning equally balances gravity:
    /// `sqrt(m g / (n k))`.
    pub fn hover_speed(&self) -> f64 {
        (self.mass * self.gravity / (self.n_rotors() as f64 * self.k_thrust)).sqrt()
    }

    /// Checks every parameter, naming the first bad one.
    ///
    /// Rejects a mass or `k_thrust` outside [`PHYSICAL_RANGE`], a `k_drag` or
    /// `rotor_inertia` or `gravity` neither 0 nor in it, an inertia
    /// that is not symmetric positive-definite or whose principal moments leave the range, no
    /// rotors, a spin other than +-1, a rotor coordinate beyond [`MAX_ARM`] (or non-finite),
    /// duplicate rotor positions, and the [`Motor`] and [`Drag`] fields ([`Motor::validate`],
    /// [`Drag::validate`]). A non-ideal motor drives at most [`MAX_MOTOR_ROTORS`] rotors.
    pub fn validate(&self) -> Result<()> {
        let (lo, hi) = (PHYSICAL_RANGE.start(), PHYSICAL_RANGE.end());
        let positive = |name: &str, v: f64, unit: &str| {
            if PHYSICAL_RANGE.contains(&v) {
                Ok(())
            } else {
                Err(Error::invalid(
                    name,
                    format!("a number in [{}, {}] ({unit})", G(*lo), G(*hi)),
                    G(v),
                ))
            }
        };
        let non_negative = |name: &str, v: f64, unit: &str| {
            if v == 0.0 || PHYSICAL_RANGE.contains(&v) {
                Ok(())
            } else {
                Err(Error::invalid(
                    name,
                    format!("0 or a number in [{}, {}] ({unit})", G(*lo), G(*hi)),
                    G(v),
                ))
            }
        };
        positive("mass", self.mass, "kg")?;
        positive("k_thrust", self.k_thrust, "N s^2")?;
        non_negative("k_drag", self.k_drag, "N m s^2")?;
        non_negative("rotor_inertia", self.rotor_inertia, "kg m^2")?;
        // Gravity pulls along world -z (0: none); a negative one has no hover speed.
        non_negative("gravity", self.gravity, "m/s^2")?;
        validate_inertia(&self.inertia)?;
        if self.rotors.is_empty() {
            return Err(Error::invalid("rotors", "at least one rotor", "none"));
        }
        self.motor.validate()?;
        self.drag.validate()?;
        if !self.motor.is_ideal() && self.rotors.len() > MAX_MOTOR_ROTORS {
            return Err(Error::invalid(
                "rotors",
                format!("at most {MAX_MOTOR_ROTORS} rotors with a first-order motor"),
                self.rotors.len(),
            ));
        }
        for (i, r) in self.rotors.iter().enumerate() {
            if !r.position.iter().all(|x| x.abs() <= MAX_ARM) {
                return Err(Error::invalid(
                    format!("rotors[{i}].position"),
                    format!("coordinates of magnitude <= {} (m)", G(MAX_ARM)),
                    format!(
                        "[{}, {}, {}]",
                        G(r.position[0]),
                        G(r.position[1]),
                        G(r.position[2])
                    ),
                ));
            }
            if r.spin != 1.0 && r.spin != -1.0 {
                return Err(Error::invalid(
                    format!("rotors[{i}].spin"),
                    "+1 or -1",
                    r.spin,
                ));
            }
            for (j, other) in self.rotors[..i].iter().enumerate() {
                if (r.position - other.position).norm() <= 1e-9 * (1.0 + r.position.norm()) {
                    return Err(Error::invalid(
                        format!("rotors[{i}].position"),
                        format!("a position distinct from rotors[{j}]"),
                        format!("{:?}", r.position.as_slice()),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The rotor-to-wrench map of this vehicle (validated).
    pub fn mixer(&self) -> Result<Mixer> {
        self.validate()?;
        Ok(Mixer::new(self))
    }

    /// The rigid-body part of the parameters (validated).
    pub fn body(&self) -> Result<RigidBody> {
        self.validate()?;
        Ok(RigidBody::new(self))
    }
}

/// Checks that `j` is symmetric (to 1e-12 relative) and positive-definite.
pub fn validate_inertia(j: &Matrix3<f64>) -> Result<()> {
    let got = || {
        let rows: Vec<String> = (0..3)
            .map(|r| format!("[{}, {}, {}]", G(j[(r, 0)]), G(j[(r, 1)]), G(j[(r, 2)])))
            .collect();
        format!("[{}]", rows.join(", "))
    };
    if !j.iter().all(|x| x.is_finite()) {
        return Err(Error::invalid(
            "inertia",
            "a finite symmetric positive-definite 3x3 matrix (kg m^2)",
            got(),
        ));
    }
    let scale = j.amax();
    if (j - j.transpose()).amax() > 1e-12 * scale {
        return Err(Error::invalid(
            "inertia",
            "a symmetric 3x3 matrix (kg m^2)",
            got(),
        ));
    }
    if j.cholesky().is_none() || scale == 0.0 {
        return Err(Error::invalid(
            "inertia",
            "a positive-definite 3x3 matrix (kg m^2)",
            got(),
        ));
    }
    let eig = j.symmetric_eigenvalues();
    if !(PHYSICAL_RANGE.contains(&eig.min()) && PHYSICAL_RANGE.contains(&eig.max())) {
        return Err(Error::invalid(
            "inertia",
            format!(
                "principal moments in [{}, {}] (kg m^2)",
                G(*PHYSICAL_RANGE.start()),
                G(*PHYSICAL_RANGE.end())
            ),
            got(),
        ));
    }
    Ok(())
}

/// What the rigid-body models need of a vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBody {
    /// Mass `m`, kg.
    pub mass: f64,
    /// Inertia `J`, kg m^2.
    pub inertia: Matrix3<f64>,
    /// `J^-1`.
    pub inertia_inv: Matrix3<f64>,
    /// Rotor inertia `Jr`, kg m^2.
    pub rotor_inertia: f64,
    /// Gravity `g`, m/s^2.
    pub gravity: f64,
    /// Drag coefficients.
    pub drag: Drag,
}

/// The most rotors a vehicle with a first-order motor may have (the motor states ride with the
/// rigid-body state in one fixed-size vector).
pub const MAX_MOTOR_ROTORS: usize = 16;

impl RigidBody {
    fn new(v: &Vehicle) -> Self {
        // Symmetrize exactly so that J_R = W^T J W is symmetric to the last bit.
        let inertia = (v.inertia + v.inertia.transpose()) * 0.5;
        Self {
            mass: v.mass,
            inertia,
            inertia_inv: inertia.cholesky().expect("validated SPD").inverse(),
            rotor_inertia: v.rotor_inertia,
            gravity: v.gravity,
            drag: v.drag,
        }
    }
}

/// The rotor inputs that reach the rigid body: thrust, rotor moments and the rotor-speed sum
/// `Omega_r` that drives the gyroscopic torques (signed by default; [`GyroscopicSum`]). `T = f64` for one state (the public type); the fast
/// rollout kernels hold one per vector lane.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Drive<T = f64> {
    /// Total thrust `T = k sum u_i^2` along `+z_body`, N.
    pub thrust: T,
    /// Rotor moment `M = sum r_i x (k u_i^2 e3) - b sum s_i u_i^2 e3`, N m (body frame).
    pub torque: [T; 3],
    /// `Omega_r = sum s_i u_i` (`sum u_i` under [`GyroscopicSum::Unsigned`]), rad/s.
    pub spin: T,
    /// `d Omega_r / dt = sum s_i u_dot_i` (`sum u_dot_i` unsigned), rad/s^2 (zero unless rates
    /// were requested).
    pub spin_rate: T,
    /// The wind `w`, world frame, m/s (zero unless a wind was given).
    pub wind: [T; 3],
    /// `U = sum u_i`, rad/s (with rotor drag only, else zero).
    pub speed_sum: T,
    /// `P = sum u_i r_i`, rad m/s (with rotor drag only, else zero).
    pub speed_moment: [T; 3],
    /// `Q = sum u_i S(r_i) D S(r_i)`, `D = diag(k_d, k_d, k_z)`, column-major: the rotor-drag
    /// moment per unit body rate, N m s (with rotor drag only, else zero). See
    /// [`crate::effects`].
    pub rotor_drag_rate: [[T; 3]; 3],
}

// The bounds sit on the (crate-private) methods: `Lane` is private to the crate.
impl<L> Drive<L> {
    /// No thrust, moment or spin.
    #[inline(always)]
    pub(crate) fn zero() -> Self
    where
        L: Lane,
    {
        let z = L::splat(0.0);
        Self {
            thrust: z,
            torque: [z; 3],
            spin: z,
            spin_rate: z,
            wind: [z; 3],
            speed_sum: z,
            speed_moment: [z; 3],
            rotor_drag_rate: [[z; 3]; 3],
        }
    }
}

/// One rotor's column of the mixer: thrust and moment per unit `u_i^2`, and its sign in the
/// gyroscopic sum `Omega_r` (one vehicle's, or one per vector lane in the fast kernels).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RotorColumn<T> {
    /// `k`, N s^2.
    pub thrust: T,
    /// `r_i x (k e3) - b s_i e3 = (k r_y, -k r_x, -b s_i)`, N m s^2 (always the rotor's spin).
    pub moment: [T; 3],
    /// The rotor's sign in `Omega_r`: `s_i` ([`GyroscopicSum::Signed`]) or `+1`
    /// ([`GyroscopicSum::Unsigned`]).
    pub spin: T,
}

impl RotorColumn<f64> {
    /// Rotor `i` of `vehicle`: the one place the switch [`Vehicle::gyroscopic_sum`] acts (the
    /// reference mixer and the fast kernels' `VehicleLanes` both build their columns here).
    pub(crate) fn of(vehicle: &Vehicle, i: usize) -> Self {
        let (k, b, rotor) = (vehicle.k_thrust, vehicle.k_drag, &vehicle.rotors[i]);
        let r = rotor.position;
        // r x (k w e3) = k w (r_y, -r_x, 0)
        Self {
            thrust: k,
            moment: [k * r.y, -k * r.x, -b * rotor.spin],
            spin: vehicle.gyroscopic_sum.sign(rotor.spin),
        }
    }
}

/// The drive of rotor speeds `speed(i)` through `columns`, and with `with_rate` the rate of
/// `Omega_r` from the rotor accelerations `rate(i)` (else zero):
///
/// ```text
/// T = sum k u_i^2,   M = sum (k r_y, -k r_x, -b s_i) u_i^2,   Omega_r = sum s_i u_i,
/// Omega_r_dot = sum s_i u_dot_i
/// ```
///
/// with `s_i` the columns' `spin` (all `+1` under [`GyroscopicSum::Unsigned`]; the moment keeps
/// the rotor's own spin).
///
/// summed rotor by rotor from zero (the same operations on `f64` and on every vector lane).
#[inline(always)]
pub(crate) fn mix<L: Lane>(
    columns: &[RotorColumn<L>],
    speed: impl Fn(usize) -> L,
    rate: impl Fn(usize) -> L,
    with_rate: bool,
) -> Drive<L> {
    // The switch taken once, outside the rotor loop, so that each copy of the loop is
    // straight-line (a per-rotor test was 7 instructions a chunk step of the fast kernels'
    // per-trajectory path, callgrind, `benches/RESULTS.md` session 13).
    if with_rate {
        mix_rotors::<L, true>(columns, speed, rate)
    } else {
        mix_rotors::<L, false>(columns, speed, rate)
    }
}

/// [`mix`]'s sums, `WITH_RATE` known.
#[inline(always)]
// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#[allow(clippy::needless_range_loop)]
fn mix_rotors<L: Lane, const WITH_RATE: bool>(
    columns: &[RotorColumn<L>],
    speed: impl Fn(usize) -> L,
    rate: impl Fn(usize) -> L,
) -> Drive<L> {
    let mut d = Drive::zero();
    for i in 0..columns.len() {
        columns[i].add_to(&mut d, speed(i), || rate(i), WITH_RATE);
    }
    d
}

impl<L: Lane> RotorColumn<L> {
    /// Adds this rotor at speed `u` to the sums of `d` ([`mix`]), and with `with_rate` its
    /// acceleration `u_dot()` to `Omega_r_dot`: one rotor's term of every sum, written once for
    /// [`mix`] and the fast kernels' motor pass (`rollout/lane_effects.rs`).
    #[inline(always)]
    pub(crate) fn add_to(
        &self,
        d: &mut Drive<L>,
        u: L,
        u_dot: impl FnOnce() -> L,
        with_rate: bool,
    ) {
        let w = u * u;
        d.thrust = self.thrust.mul_add(w, d.thrust);
        d.torque[0] = self.moment[0].mul_add(w, d.torque[0]);
        d.torque[1] = self.moment[1].mul_add(w, d.torque[1]);
        d.torque[2] = self.moment[2].mul_add(w, d.torque[2]);
        d.spin = self.spin.mul_add(u, d.spin);
        if with_rate {
            d.spin_rate = self.spin.mul_add(u_dot(), d.spin_rate);
        }
    }
}

/// Per rotor, what the rotor drag sums need: `r_i` and `S(r_i) D S(r_i)`.
#[derive(Clone, Debug, PartialEq)]
struct RotorDragColumns {
    positions: Vec<Vector3<f64>>,
    rates: Vec<Matrix3<f64>>,
}

/// The linear map from squared rotor speeds to thrust and moment (precomputed per vehicle).
#[derive(Clone, Debug, PartialEq)]
pub struct Mixer {
    columns: Vec<RotorColumn<f64>>,
    rotor_drag: Option<RotorDragColumns>,
}

impl Mixer {
    fn new(v: &Vehicle) -> Self {
        let columns = (0..v.n_rotors()).map(|i| RotorColumn::of(v, i)).collect();
        let rotor_drag = v.drag.has_rotor_drag().then(|| {
            let d = v.drag.rotor_matrix();
            RotorDragColumns {
                positions: v.rotors.iter().map(|r| r.position).collect(),
                rates: v
                    .rotors
                    .iter()
                    .map(|r| {
                        let s = r.position.cross_matrix();
                        s * d * s
                    })
                    .collect(),
            }
        });
        Self {
            columns,
            rotor_drag,
        }
    }

    /// Number of rotors.
    pub fn n_rotors(&self) -> usize {
        self.columns.len()
    }

    /// The allocation matrix `A` (4 x n, row-major) with `(T, M) = A (u_1^2, ..., u_n^2)`.
    pub fn matrix(&self) -> Vec<[f64; 4]> {
        self.columns
            .iter()
            .map(|c| [c.thrust, c.moment[0], c.moment[1], c.moment[2]])
            .collect()
    }

    /// Thrust, moment and `Omega_r` from the rotor speeds `speed(i)` (rad/s); `spin_rate` is 0.
    #[inline]
    pub fn drive(&self, speed: impl Fn(usize) -> f64) -> Drive {
        self.with_rotor_drag(mix(&self.columns, &speed, |_| 0.0, false), speed)
    }

    /// As [`Mixer::drive`], also summing the rotor accelerations `rate(i)` (rad/s^2) into
    /// `spin_rate = sum s_i u_dot_i`.
    #[inline]
    pub fn drive_with_rate(
        &self,
        speed: impl Fn(usize) -> f64,
        rate: impl Fn(usize) -> f64,
    ) -> Drive {
        self.with_rotor_drag(mix(&self.columns, &speed, rate, true), speed)
    }

    /// The mixer's columns over any real scalar `T` (constants: a dual number's `eps` part
    /// zero), for [`Mixer::drive_t`]; built once per batch by [`crate::jacobian`].
    pub(crate) fn columns_t<T: Real>(&self) -> Vec<RotorColumn<T>> {
        self.columns
            .iter()
            .map(|col| RotorColumn {
                thrust: c::<T>(col.thrust),
                moment: col.moment.map(c::<T>),
                spin: c::<T>(col.spin),
            })
            .collect()
    }

    /// [`Mixer::drive_with_rate`] (or with `with_rate` false, [`Mixer::drive`]) over any real
    /// scalar: the same mixer on the dual numbers of [`crate::jacobian`], through `columns`
    /// (this mixer's [`Mixer::columns_t`], passed in so that no evaluation allocates them).
    #[inline]
    pub(crate) fn drive_t<T: Real>(
        &self,
        columns: &[RotorColumn<T>],
        speed: impl Fn(usize) -> T,
        rate: impl Fn(usize) -> T,
        with_rate: bool,
    ) -> Drive<T> {
        debug_assert_eq!(columns.len(), self.columns.len());
        self.with_rotor_drag(mix(columns, &speed, rate, with_rate), speed)
    }

    /// `drive` with the rotor-drag sums `U`, `P`, `Q` of the speeds `speed(i)` (if the vehicle
    /// has rotor drag; else `drive` as it is).
    #[inline(always)]
    fn with_rotor_drag<T: Real>(&self, mut d: Drive<T>, speed: impl Fn(usize) -> T) -> Drive<T> {
        if let Some(rd) = &self.rotor_drag {
            let (mut p, mut q) = (Vector3::<T>::zeros(), Matrix3::<T>::zeros());
            for (i, (r, rate)) in rd.positions.iter().zip(&rd.rates).enumerate() {
                let u = speed(i);
                d.speed_sum += u;
                p += r.map(c::<T>) * u;
                q += rate.map(c::<T>) * u;
            }
            d.speed_moment = p.into();
            d.rotor_drag_rate = q.into();
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn every_listed_preset_and_layout_is_built() {
        for name in Vehicle::PRESETS {
            Vehicle::preset(name).unwrap().validate().unwrap();
        }
        assert!(Vehicle::preset("tricopter").is_err());
        // RotorPy's Crazyflie hovers at sqrt(m g / (4 k)) = 1788.6 rad/s, inside its motor range.
        let cf = Vehicle::crazyflie();
        assert_relative_eq!(cf.hover_speed(), 1788.55, max_relative = 1e-5);
        assert!(cf.hover_speed() < cf.motor.speed_max);
        for kind in layout::NAMES {
            let rotors = layout::by_name(kind, 0.2, None).unwrap();
            assert_eq!(
                rotors.iter().map(|r| r.spin).collect::<Vec<_>>(),
                alternating_spins(rotors.len())
            );
        }
    }

    #[test]
    fn quad_plus_matches_design_formula() {
        let v = Vehicle::paper();
        let m = v.mixer().unwrap();
        let u = [470.0, 480.0, 475.0, 478.0];
        let d = m.drive(|i| u[i]);
        let (l, k, b) = (0.225, v.k_thrust, v.k_drag);
        let sq = |x: f64| x * x;
        assert_relative_eq!(
            d.thrust,
            k * u.iter().map(|x| x * x).sum::<f64>(),
            max_relative = 1e-15
        );
        assert_relative_eq!(
            d.torque[0],
            l * k * (sq(u[3]) - sq(u[1])),
            max_relative = 1e-12
        );
        assert_relative_eq!(
            d.torque[1],
            l * k * (sq(u[2]) - sq(u[0])),
            max_relative = 1e-12
        );
        assert_relative_eq!(
            d.torque[2],
            b * (-sq(u[0]) + sq(u[1]) - sq(u[2]) + sq(u[3])),
            max_relative = 1e-12
        );
        assert_relative_eq!(d.spin, u[0] - u[1] + u[2] - u[3]);
    }

    #[test]
    fn paper_preset_hovers_at_476() {
        assert_relative_eq!(Vehicle::paper().hover_speed(), 476.0, max_relative = 1e-4);
    }

    #[test]
    fn validate_names_the_field() {
        type Mutation = Box<dyn Fn(&mut Vehicle)>;
        let cases: Vec<(Mutation, &str)> = vec![
            (Box::new(|v| v.mass = 0.0), "mass"),
            (Box::new(|v| v.mass = f64::NAN), "mass"),
            (Box::new(|v| v.k_thrust = -1.0), "k_thrust"),
            (Box::new(|v| v.k_drag = -1e-9), "k_drag"),
            (Box::new(|v| v.rotor_inertia = -1.0), "rotor_inertia"),
            (Box::new(|v| v.gravity = f64::INFINITY), "gravity"),
            (Box::new(|v| v.inertia[(0, 1)] = 1e-3), "inertia"),
            (Box::new(|v| v.inertia[(2, 2)] = -1.0), "inertia"),
            (Box::new(|v| v.rotors.clear()), "rotors"),
            (Box::new(|v| v.rotors[1].spin = 0.5), "rotors[1].spin"),
            (
                Box::new(|v| v.rotors[3].position = v.rotors[0].position),
                "rotors[3].position",
            ),
        ];
        for (mutate, field) in cases {
            let mut v = Vehicle::paper();
            mutate(&mut v);
            match v.validate() {
                Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, field),
                other => panic!("{field}: expected InvalidParameter, got {other:?}"),
            }
        }
    }

    #[test]
    fn layouts_are_balanced() {
        for rotors in [
            layout::quad_x(0.2, &alternating_spins(4)).unwrap(),
            layout::hexa_x(0.3, &alternating_spins(6)).unwrap(),
            layout::octo_x(0.4, &alternating_spins(8)).unwrap(),
        ] {
            let v = Vehicle {
                rotors,
                ..Vehicle::paper()
            };
            let d = v.mixer().unwrap().drive(|_| 400.0);
            assert!(Vector3::from(d.torque).norm() < 1e-12 * d.thrust);
            assert!(d.spin.abs() < 1e-12);
        }
    }
}
