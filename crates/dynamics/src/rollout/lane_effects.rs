//! The effects of docs/design.md section 7 per lane, for the fast kernels: first-order motors,
//! rotor (H-force), parasitic and linear drag, and the wind, with the equations of
//! `effects.rs` (the scalar reference, [`crate::effects`]):
//!
//! ```text
//! motor:        u_dot_i = (clamp(u_cmd_i, u_min, u_max) - u_i) / tau_m
//! air velocity: v_a = v - R^T w                                   (body frame)
//! rotor sums:   U = sum u_i,  P = sum u_i r_i,  Q = sum u_i S(r_i) D S(r_i),  D = diag(k_d, k_d, k_z)
//! body force:   -D (U v_a + omega x P) - |v_a| diag(c_D) v_a      (rotor + parasitic drag)
//! world force:  -diag(A) (p_dot - w)                              (linear drag, Luukkonen's A)
//! moment:       -P x (D v_a) + Q omega                            (the rotor drag's, about the centre of mass)
//! ```
//!
//! Every parameter is held per lane ([`EffectLanes`]), so each trajectory of a batch may fly its
//! own motor and drag coefficients; the wind is per trajectory too ([`WindLanes`]). The algebra
//! differs from the reference by rounding only (fused multiply-adds, `1 / tau_m` multiplied
//! instead of divided by, the order of the sums); `tests/simd_kernels.rs` checks it. Where the
//! motor and drag enter each model: `lane_models.rs` (as `models/*.rs`).

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use super::inputs::Nodes;
use super::kinematics::{axpy, cross, dot, mat_vec, sub, Vec3};
use crate::effects::Wind;
use crate::lanes::Lane;
use crate::scheme::MAX_STAGES;
use crate::vehicle::{Drive, Vehicle};

/// The motor and drag parameters of `W` trajectories, one per lane.
#[derive(Clone, Debug)]
pub struct EffectLanes<L: Lane> {
    /// `1 / tau_m` (zero for an ideal motor; its rate is never used then).
    pub inv_time_constant: L,
    /// `u_min`, rad/s.
    pub speed_min: L,
    /// `u_max`, rad/s.
    pub speed_max: L,
    /// Luukkonen's `A`, N s/m.
    pub linear: Vec3<L>,
    /// `c_D`, N s^2/m^2.
    pub parasitic: Vec3<L>,
    /// `(k_d, k_d, k_z)`, the diagonal of `D`, N s^2/m.
    pub rotor: Vec3<L>,
    /// Some lane has drag of any kind (else the models skip the drag).
    pub any_drag: bool,
    /// Some lane has rotor drag (else the rotor sums `U`, `P`, `Q` are not formed).
    pub any_rotor_drag: bool,
    /// Per rotor: its hub `r_i`, m.
    pub hubs: Vec<Vec3<L>>,
    /// Per rotor: `S(r_i) D S(r_i)` (columns), as the reference's `Mixer`.
    pub hub_rates: Vec<[Vec3<L>; 3]>,
}

impl<L: Lane> EffectLanes<L> {
    /// Lane `l` takes the (validated) vehicle `vehicle(l)`.
    pub fn new<'a>(vehicle: impl Fn(usize) -> &'a Vehicle) -> Self {
        let n = vehicle(0).n_rotors();
        let lanes = |f: &dyn Fn(&Vehicle) -> f64| L::from_fn(|l| f(vehicle(l)));
        let vec3 = |f: &dyn Fn(&Vehicle, usize) -> f64| -> Vec3<L> {
            std::array::from_fn(|j| L::from_fn(|l| f(vehicle(l), j)))
        };
        let rates = |l: usize, i: usize| {
            let v = vehicle(l);
            let s = v.rotors[i].position.cross_matrix();
            s * v.drag.rotor_matrix() * s
        };
        let motor = |v: &Vehicle| {
            if v.motor.is_ideal() {
                0.0
            } else {
                1.0 / v.motor.time_constant
            }
        };
        Self {
            inv_time_constant: lanes(&motor),
            speed_min: lanes(&|v| v.motor.speed_min),
            speed_max: lanes(&|v| v.motor.speed_max),
            linear: vec3(&|v, j| v.drag.linear[j]),
            parasitic: vec3(&|v, j| v.drag.parasitic[j]),
            rotor: vec3(&|v, j| v.drag.rotor[j / 2]),
            any_drag: (0..L::W).any(|l| !vehicle(l).drag.is_zero()),
            any_rotor_drag: (0..L::W).any(|l| vehicle(l).drag.has_rotor_drag()),
            hubs: (0..n)
                .map(|i| std::array::from_fn(|j| L::from_fn(|l| vehicle(l).rotors[i].position[j])))
                .collect(),
            hub_rates: (0..n)
                .map(|i| {
                    std::array::from_fn(|c| {
                        std::array::from_fn(|r| L::from_fn(|l| rates(l, i)[(r, c)]))
                    })
                })
                .collect(),
        }
    }

    /// The motor's `u_dot = (clamp(command, u_min, u_max) - speed) / tau_m`.
    #[inline(always)]
    pub fn motor_rate(&self, command: L, speed: L) -> L {
        (command.clamp(self.speed_min, self.speed_max) - speed) * self.inv_time_constant
    }

    /// Adds the rotor sums `U`, `P`, `Q` of the speeds `speed(i)` to `drive` (with rotor drag in
    /// some lane; else leaves them zero, as the reference's `Mixer`).
    #[inline(always)]
    pub fn rotor_sums(&self, speed: impl Fn(usize) -> L, drive: &mut Drive<L>) {
        if !self.any_rotor_drag {
            return;
        }
        for i in 0..self.hubs.len() {
            let u = speed(i);
            let (r, q) = (&self.hubs[i], &self.hub_rates[i]);
            drive.speed_sum = drive.speed_sum + u;
            for j in 0..3 {
                drive.speed_moment[j] = r[j].mul_add(u, drive.speed_moment[j]);
                for k in 0..3 {
                    drive.rotor_drag_rate[j][k] = q[j][k].mul_add(u, drive.rotor_drag_rate[j][k]);
                }
            }
        }
    }

    /// The drag at world velocity `p_dot`, body velocity `v = R^T p_dot` and body rate `omega`
    /// under `drive` (its wind and rotor sums), `r_t_mul` the map `R^T` of the attitude (module docs;
    /// the reference's `drag_wrench`).
    #[inline(always)]
    pub fn drag(
        &self,
        drive: &Drive<L>,
        r_t_mul: impl Fn(Vec3<L>) -> Vec3<L>,
        p_dot: &Vec3<L>,
        v: &Vec3<L>,
        omega: &Vec3<L>,
    ) -> DragLanes<L> {
        let w = drive.wind;
        let v_a = sub(v, &r_t_mul(w));
        let speed = dot(&v_a, &v_a).sqrt();
        let mut body_force = [L::splat(0.0); 3];
        let mut world_force = [L::splat(0.0); 3];
        for j in 0..3 {
            body_force[j] = -(speed * (self.parasitic[j] * v_a[j]));
            world_force[j] = -(self.linear[j] * (p_dot[j] - w[j]));
        }
        let mut moment = [L::splat(0.0); 3];
        if self.any_rotor_drag {
            let p = drive.speed_moment;
            let hub = axpy(&v_a, drive.speed_sum, &cross(omega, &p));
            let d_va: Vec3<L> = std::array::from_fn(|j| self.rotor[j] * v_a[j]);
            for j in 0..3 {
                body_force[j] = (-self.rotor[j]).mul_add(hub[j], body_force[j]);
            }
            moment = sub(&mat_vec(&drive.rotor_drag_rate, omega), &cross(&p, &d_va));
        }
        DragLanes {
            body_force,
            world_force,
            moment,
        }
    }
}

/// The drag forces and moment at one state per lane (the reference's `DragWrench`).
#[derive(Clone, Copy, Debug)]
pub struct DragLanes<L> {
    /// Rotor plus parasitic drag, body frame, N.
    pub body_force: Vec3<L>,
    /// Linear drag, world frame, N.
    pub world_force: Vec3<L>,
    /// The rotor drag's moment, body frame, N m.
    pub moment: Vec3<L>,
}

/// The wind of a chunk's trajectories (world frame, m/s), per stage of each step.
#[derive(Clone, Debug)]
pub enum WindLanes<'a, L: Lane> {
    /// No wind in any lane.
    Calm,
    /// A constant wind per lane.
    Fixed(Vec3<L>),
    /// Every lane has the same wind (not held): evaluated once per stage (as the reference,
    /// `Wind::at`) and splat; once for a whole task when all its chunks have the same
    /// ([`WindLanes::same`]).
    Same(Wind<'a>),
    /// A held wind per lane, `(steps, 3)` rows each: one row per step, gathered.
    Held([&'a [f64]; 8]),
    /// A sinusoid per lane, `offset + amplitude sin(omega t + phase)` per axis, in lanes.
    Sine {
        /// Offsets, m/s.
        offset: Vec3<L>,
        /// Amplitudes, m/s.
        amplitude: Vec3<L>,
        /// Angular frequencies, rad/s.
        omega: Vec3<L>,
        /// Phases, rad.
        phase: Vec3<L>,
    },
    /// Anything else: each lane's wind evaluated by `Wind::at`.
    Each(Box<[Wind<'a>; 8]>),
}

impl<'a, L: Lane> WindLanes<'a, L> {
    /// Lane `l` flies in `wind(l)`.
    pub fn new(wind: impl Fn(usize) -> Wind<'a>) -> Self {
        let each: [Wind<'a>; 8] = std::array::from_fn(|l| if l < L::W { wind(l) } else { wind(0) });
        let lanes = &each[..L::W];
        if lanes.iter().all(Wind::is_calm) {
            return Self::Calm;
        }
        if lanes
            .iter()
            .all(|w| matches!(w, Wind::Constant(_) | Wind::Calm))
        {
            let c = |l: usize, j: usize| match lanes[l] {
                Wind::Constant(w) => w[j],
                _ => 0.0,
            };
            return Self::Fixed(std::array::from_fn(|j| L::from_fn(|l| c(l, j))));
        }
        if lanes.iter().all(|w| matches!(w, Wind::Held(_))) {
            let rows = |l: usize| match lanes[l] {
                Wind::Held(rows) => rows,
                _ => &[],
            };
            return Self::Held(std::array::from_fn(|l| rows(l.min(L::W - 1))));
        }
        if lanes.iter().all(|w| *w == lanes[0]) {
            return Self::Same(lanes[0]);
        }
        if lanes.iter().all(|w| matches!(w, Wind::Sinusoid { .. })) {
            let field = |k: usize| -> Vec3<L> {
                std::array::from_fn(|j| {
                    L::from_fn(|l| match lanes[l] {
                        Wind::Sinusoid {
                            offset,
                            amplitude,
                            omega,
                            phase,
                        } => [offset, amplitude, omega, phase][k][j],
                        _ => 0.0,
                    })
                })
            };
            return Self::Sine {
                offset: field(0),
                amplitude: field(1),
                omega: field(2),
                phase: field(3),
            };
        }
        Self::Each(Box::new(each))
    }

    /// The wind every lane of every chunk of `chunks` has, if they all have the same one.
    pub fn same(chunks: &[Self]) -> bool {
        match chunks.first() {
            Some(Self::Same(w)) => chunks.iter().all(|c| matches!(c, Self::Same(v) if v == w)),
            Some(Self::Calm) => chunks.iter().all(|c| matches!(c, Self::Calm)),
            _ => false,
        }
    }

    /// The wind at each stage of step `step` (stage times `times`, distinct nodes `nodes`).
    #[inline(always)]
    pub fn at(&self, nodes: &Nodes, step: usize, times: &[f64], out: &mut [Vec3<L>; MAX_STAGES]) {
        match self {
            Self::Calm => {}
            Self::Fixed(w) => out[..times.len()].fill(*w),
            Self::Held(rows) => {
                let w: Vec3<L> = std::array::from_fn(|j| L::from_fn(|l| rows[l][3 * step + j]));
                out[..times.len()].fill(w);
            }
            Self::Sine {
                offset,
                amplitude,
                omega,
                phase,
            } => {
                for s in 0..times.len() {
                    match nodes.repeats(s) {
                        Some(f) => out[s] = out[f],
                        None => {
                            let t = L::splat(times[s]);
                            out[s] = std::array::from_fn(|j| {
                                let (sin, _) = omega[j].mul_add(t, phase[j]).sin_cos();
                                amplitude[j].mul_add(sin, offset[j])
                            });
                        }
                    }
                }
            }
            Self::Same(wind) => {
                for s in 0..times.len() {
                    match nodes.repeats(s) {
                        Some(f) => out[s] = out[f],
                        None => {
                            let w = wind.at(step, times[s]);
                            out[s] = [L::splat(w.x), L::splat(w.y), L::splat(w.z)];
                        }
                    }
                }
            }
            Self::Each(winds) => {
                for s in 0..times.len() {
                    match nodes.repeats(s) {
                        Some(f) => out[s] = out[f],
                        None => {
                            let mut a = [[0.0; 8]; 3];
                            for l in 0..L::W {
                                let w = winds[l].at(step, times[s]);
                                for j in 0..3 {
                                    a[j][l] = w[j];
                                }
                            }
                            out[s] = [L::load(&a[0]), L::load(&a[1]), L::load(&a[2])];
                        }
                    }
                }
            }
        }
    }
}
