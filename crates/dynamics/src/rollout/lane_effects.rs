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
//! With every rotor in the body's `xy` plane (`r_z = 0`: [`EffectLanes::planar`]) `P_z = 0` and
//! `S(r_i) D S(r_i) = [[-k_z r_y^2, k_z r_x r_y, 0], [k_z r_x r_y, -k_z r_x^2, 0], [0, 0,
//! -k_d (r_x^2 + r_y^2)]]`: the zero products are skipped.
//!
//! Every parameter is held per lane ([`EffectLanes`]), so each trajectory of a batch may fly its
//! own motor and drag coefficients; the wind is per trajectory too ([`WindLanes`]). The algebra
//! differs from the reference by rounding only (fused multiply-adds, `1 / tau_m` multiplied
//! instead of divided by, the order of the sums, `Q` summed as the symmetric matrix it is: six
//! entries per rotor, not nine; N-E's isotropic linear drag `R^T (-A (R v - w)) = -A v_a` taken
//! in the body frame, without the rotation); `tests/simd_kernels.rs` checks it. A term no lane
//! has (no parasitic, linear or rotor drag; calm air) is skipped, not computed as zero. With
//! first-order motors the motor rates, the mixer and the rotor sums are one pass over the rotors
//! ([`EffectLanes::motor_drive`]). As everywhere in the kernels (`lanes.rs`), the hot code has no
//! `std::array::from_fn`: its closure may stay out of line, compiled without the kernel's
//! target features (it did, in the drag and the wind, costing more than the drag itself).
//! Where the motor and drag enter each model:
//! `lane_models.rs` (as `models/*.rs`).

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use super::inputs::Nodes;
use super::kinematics::{axpy, cross, dot, mat_vec, sub, Vec3};
use crate::effects::Wind;
use crate::lanes::Lane;
use crate::scheme::MAX_STAGES;
use crate::vehicle::{Drive, RotorColumn, Vehicle};

/// The six entries of a symmetric 3 x 3 matrix, `(0,0), (1,0), (2,0), (1,1), (2,1), (2,2)`
/// (its lower triangle by columns).
const SYMMETRIC: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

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
    /// Some lane has parasitic drag (else `|v_a|` is not formed).
    pub any_parasitic: bool,
    /// Some lane has linear drag.
    pub any_linear: bool,
    /// Every lane's linear drag is isotropic (`A_x = A_y = A_z`): N-E takes it in the body
    /// frame, `-A v_a`, which is `R^T (-A (p_dot - w))` with `p_dot = R v`.
    pub linear_isotropic: bool,
    /// Every lane flies in calm air (set by the task from its [`WindLanes`]; `false` is always
    /// right): `v_a = v`, no rotation of the wind.
    pub calm: bool,
    /// Every lane's rotors all lie in the body's `xy` plane (`r_z = 0`, the common multirotor):
    /// then `P_z = 0` and `S(r_i) D S(r_i)` has no `(0,2)`, `(1,2)` entries, so the rotor sums
    /// take 2 + 4 fused multiply-adds per rotor, not 3 + 6, and `omega x P`, `P x (D v_a)` and
    /// `Q omega` skip their zero products ([`EffectLanes::body_drag`]). The skipped products
    /// are exact zeros: the results are the general form's, bit for bit (up to the sign of a
    /// zero), for finite speeds and rates.
    pub planar: bool,
    /// Per rotor: its hub `r_i`, m.
    pub hubs: Vec<Vec3<L>>,
    /// Per rotor: `S(r_i) D S(r_i)`, a symmetric matrix, as its six entries [`SYMMETRIC`]
    /// (the reference's `Mixer` forms all nine).
    pub hub_rates: Vec<[L; 6]>,
}

impl<L: Lane> EffectLanes<L> {
    /// Lane `l` takes the (validated) vehicle `vehicle(l)`.
    pub fn new<'a>(vehicle: impl Fn(usize) -> &'a Vehicle) -> Self {
        let n = vehicle(0).n_rotors();
        let lanes = |f: &dyn Fn(&Vehicle) -> f64| L::from_fn(|l| f(vehicle(l)));
        let vec3 = |f: &dyn Fn(&Vehicle, usize) -> f64| -> Vec3<L> {
            std::array::from_fn(|j| L::from_fn(|l| f(vehicle(l), j)))
        };
        let any_rotor_drag = (0..L::W).any(|l| vehicle(l).drag.has_rotor_drag());
        // S(r_i) D S(r_i) of lane l's rotor i, each formed once (as the reference's `Mixer`);
        // none without rotor drag (they are not read then).
        let rates: Vec<Vec<nalgebra::Matrix3<f64>>> = if any_rotor_drag {
            (0..L::W)
                .map(|l| {
                    let v = vehicle(l);
                    let d = v.drag.rotor_matrix();
                    v.rotors
                        .iter()
                        .map(|r| {
                            let s = r.position.cross_matrix();
                            s * d * s
                        })
                        .collect()
                })
                .collect()
        } else {
            Vec::new()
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
            any_rotor_drag,
            any_parasitic: (0..L::W).any(|l| vehicle(l).drag.parasitic.iter().any(|&c| c != 0.0)),
            any_linear: (0..L::W).any(|l| vehicle(l).drag.linear.iter().any(|&c| c != 0.0)),
            linear_isotropic: (0..L::W).all(|l| {
                let a = vehicle(l).drag.linear;
                a[0] == a[1] && a[1] == a[2]
            }),
            calm: false,
            planar: (0..L::W).all(|l| vehicle(l).rotors.iter().all(|r| r.position.z == 0.0)),
            hubs: (0..n)
                .map(|i| std::array::from_fn(|j| L::from_fn(|l| vehicle(l).rotors[i].position[j])))
                .collect(),
            hub_rates: if any_rotor_drag {
                (0..n)
                    .map(|i| SYMMETRIC.map(|(c, r)| L::from_fn(|l| rates[l][i][(r, c)])))
                    .collect()
            } else {
                Vec::new()
            },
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
        let mut q = [L::splat(0.0); 6];
        for i in 0..self.hubs.len() {
            self.add_rotor(i, speed(i), drive, &mut q);
        }
        Self::set_rotor_drag_rate(drive, &q);
    }

    /// Rotor `i`'s terms of `U`, `P` (into `drive`) and `Q` (its entries [`SYMMETRIC`], into
    /// `q`) at speed `u`.
    #[inline(always)]
    fn add_rotor(&self, i: usize, u: L, drive: &mut Drive<L>, q: &mut [L; 6]) {
        let (r, rate) = (&self.hubs[i], &self.hub_rates[i]);
        drive.speed_sum = drive.speed_sum + u;
        if self.planar {
            // r_z = 0: P_z and Q's (0,2), (1,2) entries stay zero.
            for j in 0..2 {
                drive.speed_moment[j] = r[j].mul_add(u, drive.speed_moment[j]);
            }
            for e in [0, 1, 3, 5] {
                q[e] = rate[e].mul_add(u, q[e]);
            }
            return;
        }
        for j in 0..3 {
            drive.speed_moment[j] = r[j].mul_add(u, drive.speed_moment[j]);
        }
        for e in 0..6 {
            q[e] = rate[e].mul_add(u, q[e]);
        }
    }

    /// `drive`'s `Q` (columns) from its entries [`SYMMETRIC`].
    #[inline(always)]
    fn set_rotor_drag_rate(drive: &mut Drive<L>, q: &[L; 6]) {
        for (e, &(c, r)) in SYMMETRIC.iter().enumerate() {
            drive.rotor_drag_rate[c][r] = q[e];
            drive.rotor_drag_rate[r][c] = q[e];
        }
    }

    /// The drive of first-order motors at speeds `speed(i)` under the commands `command(i)`, in
    /// one pass over the rotors: each motor's rate `u_dot_i` ([`EffectLanes::motor_rate`],
    /// handed to `rate(i, u_dot_i)`), the mixer of `columns` ([`crate::vehicle::mix`]: the same
    /// sums in the same order, with `spin_rate` from the motor rates if `with_rate`) and the
    /// rotor sums ([`EffectLanes::rotor_sums`]).
    #[inline(always)]
    pub fn motor_drive(
        &self,
        columns: &[RotorColumn<L>],
        command: impl Fn(usize) -> L,
        speed: impl Fn(usize) -> L,
        mut rate: impl FnMut(usize, L),
        with_rate: bool,
    ) -> Drive<L> {
        let mut d = Drive::zero();
        let mut q = [L::splat(0.0); 6];
        for i in 0..columns.len() {
            let col = &columns[i];
            let u = speed(i);
            let u_dot = self.motor_rate(command(i), u);
            rate(i, u_dot);
            col.add_to(&mut d, u, || u_dot, with_rate);
            if self.any_rotor_drag {
                self.add_rotor(i, u, &mut d, &mut q);
            }
        }
        if self.any_rotor_drag {
            Self::set_rotor_drag_rate(&mut d, &q);
        }
        d
    }

    /// The air velocity in the body frame `v_a = v - R^T w` at body velocity `v` (`v` itself in
    /// calm air), `r_t_mul` the map `R^T`.
    #[inline(always)]
    pub fn air_velocity(
        &self,
        drive: &Drive<L>,
        r_t_mul: impl Fn(Vec3<L>) -> Vec3<L>,
        v: &Vec3<L>,
    ) -> Vec3<L> {
        if self.calm {
            *v
        } else {
            sub(v, &r_t_mul(drive.wind))
        }
    }

    /// The velocity relative to the air in the world frame, `p_dot - w` (`p_dot` in calm air).
    #[inline(always)]
    pub fn relative_velocity(&self, drive: &Drive<L>, p_dot: &Vec3<L>) -> Vec3<L> {
        if self.calm {
            *p_dot
        } else {
            sub(p_dot, &drive.wind)
        }
    }

    /// The linear drag `-diag(A) a`: of `a = p_dot - w` the world force, of `a = v_a` (isotropic
    /// `A`, [`EffectLanes::linear_isotropic`]) its body-frame form.
    #[inline(always)]
    pub fn linear_force(&self, a: &Vec3<L>) -> Vec3<L> {
        let mut f = [L::splat(0.0); 3];
        for j in 0..3 {
            f[j] = -(self.linear[j] * a[j]);
        }
        f
    }

    /// The rotor and parasitic drag at air velocity `v_a` (body frame) and body rate `omega`
    /// under `drive`'s rotor sums: the body force `-D (U v_a + omega x P) - |v_a| diag(c_D) v_a`
    /// and the moment `-P x (D v_a) + Q omega` (module docs; the reference's `drag_wrench`
    /// without the linear drag), or `None` if no lane has either.
    #[inline(always)]
    pub fn body_drag(
        &self,
        drive: &Drive<L>,
        v_a: &Vec3<L>,
        omega: &Vec3<L>,
    ) -> Option<(Vec3<L>, Option<Vec3<L>>)> {
        let mut body_force = [L::splat(0.0); 3];
        if self.any_parasitic {
            let speed = dot(v_a, v_a).sqrt();
            for j in 0..3 {
                body_force[j] = -(speed * (self.parasitic[j] * v_a[j]));
            }
        }
        if !self.any_rotor_drag {
            return self.any_parasitic.then_some((body_force, None));
        }
        let p = drive.speed_moment;
        let omega_x_p = if self.planar {
            // `cross` with p_z = 0 (the same operations, the zero products left out).
            [
                -(omega[2] * p[1]),
                omega[2] * p[0],
                omega[0].mul_add(p[1], -(omega[1] * p[0])),
            ]
        } else {
            cross(omega, &p)
        };
        let hub = axpy(v_a, drive.speed_sum, &omega_x_p);
        let mut d_va = [L::splat(0.0); 3];
        for j in 0..3 {
            d_va[j] = self.rotor[j] * v_a[j];
            body_force[j] = (-self.rotor[j]).mul_add(hub[j], body_force[j]);
        }
        let (q_omega, p_x_d_va) = if self.planar {
            // `mat_vec` with Q's (0,2), (1,2) entries zero and `cross` with p_z = 0.
            let q = &drive.rotor_drag_rate;
            (
                [
                    q[1][0].mul_add(omega[1], q[0][0] * omega[0]),
                    q[1][1].mul_add(omega[1], q[0][1] * omega[0]),
                    q[2][2] * omega[2],
                ],
                [
                    p[1] * d_va[2],
                    -(p[0] * d_va[2]),
                    p[0].mul_add(d_va[1], -(p[1] * d_va[0])),
                ],
            )
        } else {
            (mat_vec(&drive.rotor_drag_rate, omega), cross(&p, &d_va))
        };
        let moment = sub(&q_omega, &p_x_d_va);
        Some((body_force, Some(moment)))
    }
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
                let mut w = [L::splat(0.0); 3];
                for j in 0..3 {
                    w[j] = L::from_fn(
                        #[inline(always)]
                        |l| rows[l][3 * step + j],
                    );
                }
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
                            for j in 0..3 {
                                let (sin, _) = omega[j].mul_add(t, phase[j]).sin_cos();
                                out[s][j] = amplitude[j].mul_add(sin, offset[j]);
                            }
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
