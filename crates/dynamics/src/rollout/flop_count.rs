//! Floating-point work of the fast kernels, counted rather than estimated by hand (printed by
//! `cargo bench --bench flops`).
//!
//! The kernels' own generic code (`lane_models.rs`, `kinematics.rs`, the mixer, the stage loop,
//! [`vector_sin_cos`](crate::lanes::vector_sin_cos)) runs on [`Counted`], a one-lane [`Lane`]
//! that counts its operations: a fused multiply-add is 2 flops; negations, absolute values,
//! comparisons, blends and bit operations are counted apart ("other"), not as flops. The
//! counting lane lives here, inside the crate, because [`Lane`] is private to it.

use std::cell::Cell;
use std::ops::{Add, Div, Mul, Neg, Sub};

use super::inputs::RotorDrive;
use super::kinematics::SequenceAxes;
use super::lane_effects::EffectLanes;
use super::lane_models::{
    EulerLagrangeLanes, LaneModel, NewtonEulerLanes, RevisedEulerLagrangeLanes, VehicleLanes,
};
use super::task::effect_drive_of;
use crate::effects::{Drag, Motor};
use crate::lanes::{Lane, Shuffle};
use crate::models::{ModelKind, ModelOptions};
use crate::scheme::ODE4;
use crate::sequence::{EulerSequence, Trig};
use crate::vehicle::{mix, Vehicle};

/// Operations of one piece of work, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OpCounts {
    /// Additions and subtractions.
    pub add: u64,
    /// Multiplications.
    pub mul: u64,
    /// Fused multiply-adds.
    pub fma: u64,
    /// Divisions.
    pub div: u64,
    /// Negations, absolute values, comparisons, blends, sign flips (not flops).
    pub other: u64,
}

impl OpCounts {
    /// Floating-point operations, a fused multiply-add counting 2.
    pub fn flops(&self) -> u64 {
        self.add + self.mul + 2 * self.fma + self.div
    }
}

/// Work per lane (one trajectory) of one fast-kernel model: paper vehicle, sequence `zyx`,
/// gyroscopic torque on, `ode4`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelFlops {
    /// The model.
    pub model: ModelKind,
    /// Sines and cosines of the three angles (one stage).
    pub trig: OpCounts,
    /// One evaluation of the right-hand side (one stage).
    pub derivative: OpCounts,
    /// Flops of one `ode4` step through the kernels' stage loop: four stages of sines, cosines
    /// and right-hand side, and the stage combinations (12 fused multiply-adds per nonzero
    /// `a_ij` and `b_i`). Not in it: the mixer and the conversion of a stored sample to `q`.
    pub rk4_step: u64,
    /// One mixing of four rotor speeds into thrust, moment and `Omega_r` (with a shared input
    /// and vehicle, once per distinct node and step for a whole task of trajectories).
    pub mixer: OpCounts,
    /// The conversion of a native state to canonical `q` (for each stored sample).
    pub to_q: OpCounts,
    /// With every effect of docs/design.md section 7 on (`benches/effects_cost.py`'s vehicle:
    /// a first-order motor per rotor, isotropic linear, parasitic and rotor drag, a wind), one
    /// stage's motor pass (`EffectLanes::motor_drive`: the motor rates, the mixer of the motor
    /// states and the rotor-drag sums `U`, `P`, `Q`), per trajectory: with motors the speeds
    /// differ from lane to lane, so this mixer runs per chunk and stage, not once per task.
    pub effects_drive: OpCounts,
    /// The same stage's right-hand side with the drag and the wind (the wind itself, the same
    /// for every trajectory, is evaluated once per stage for a whole task and not counted).
    pub effects_derivative: OpCounts,
    /// Flops of one `ode4` step of the effects kernel: four stages of sines, cosines, motor
    /// pass and right-hand side, and the stage combinations of the 16-row state `[x, u]`.
    pub effects_rk4_step: u64,
}

thread_local! {
    static OPS: Cell<OpCounts> = const {
        Cell::new(OpCounts { add: 0, mul: 0, fma: 0, div: 0, other: 0 })
    };
}

fn bump(kind: fn(&mut OpCounts) -> &mut u64) {
    OPS.with(|c| {
        let mut v = c.get();
        *kind(&mut v) += 1;
        c.set(v);
    });
}

/// The counts since the last call, reset.
fn take() -> OpCounts {
    OPS.with(|c| c.replace(OpCounts::default()))
}

/// One lane that counts what it computes.
#[derive(Clone, Copy, Debug)]
struct Counted(f64);

impl Add for Counted {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        bump(|c| &mut c.add);
        Self(self.0 + o.0)
    }
}

impl Sub for Counted {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        bump(|c| &mut c.add);
        Self(self.0 - o.0)
    }
}

impl Mul for Counted {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        bump(|c| &mut c.mul);
        Self(self.0 * o.0)
    }
}

impl Div for Counted {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        bump(|c| &mut c.div);
        Self(self.0 / o.0)
    }
}

impl Neg for Counted {
    type Output = Self;
    fn neg(self) -> Self {
        bump(|c| &mut c.other);
        Self(-self.0)
    }
}

impl Lane for Counted {
    const W: usize = 1;
    fn supported() -> bool {
        true
    }
    fn splat(x: f64) -> Self {
        Self(x)
    }
    fn load(a: &[f64; 8]) -> Self {
        Self(a[0])
    }
    fn store(self, out: &mut [f64; 8]) {
        out[0] = self.0;
    }
    fn mul_add(self, b: Self, c: Self) -> Self {
        bump(|c| &mut c.fma);
        Self(self.0.mul_add(b.0, c.0))
    }
    fn abs(self) -> Self {
        bump(|c| &mut c.other);
        Self(self.0.abs())
    }
    fn sqrt(self) -> Self {
        bump(|c| &mut c.div);
        Self(self.0.sqrt())
    }
    fn clamp(self, lo: Self, hi: Self) -> Self {
        bump(|c| &mut c.other);
        bump(|c| &mut c.other);
        Self(self.0.clamp(lo.0, hi.0))
    }
    fn lt(self, o: Self) -> u32 {
        bump(|c| &mut c.other);
        u32::from(self.0 < o.0)
    }
    fn quadrant(shifted: Self, s: Self, c: Self) -> (Self, Self) {
        // Two blends and two sign flips (and the integer operations that make their masks).
        for _ in 0..4 {
            bump(|c| &mut c.other);
        }
        let (sin, cos) = f64::quadrant(shifted.0, s.0, c.0);
        (Self(sin), Self(cos))
    }
}

/// One lane: nothing to move (the effects' glue asks for [`Shuffle`]).
impl Shuffle for Counted {
    fn gather3(a: Self, _b: Self, _c: Self) -> Self {
        a
    }
    fn broadcast(self, _l: usize) -> Self {
        self
    }
}

/// What one stage of the effects kernel reads (see [`ModelFlops::effects_drive`]).
struct EffectsWork<'a> {
    vehicle: &'a VehicleLanes<Counted>,
    options: &'a ModelOptions,
    axes: &'a SequenceAxes,
    effects: EffectLanes<Counted>,
    /// The commands of the four rotors.
    speeds: [Counted; 4],
    wind: [Counted; 3],
}

impl EffectsWork<'_> {
    /// One stage of model `M` at `z = [x, u]`, as the effects kernel takes it (`task.rs`,
    /// `stage_derivative` under `TaskInputs::effect_drive`): its sines and cosines, the motor
    /// pass, the right-hand side with the drag; the counts of the motor pass and of the
    /// right-hand side.
    fn stage<M: LaneModel>(&self, z: &[Counted; 16]) -> ([Counted; 16], [OpCounts; 3]) {
        let x: [Counted; 12] = std::array::from_fn(|i| z[i]);
        let t = Trig::of([x[3], x[4], x[5]]);
        let mut zd = [Counted(0.0); 16];
        let trig_ops = take();
        let drive = effect_drive_of(
            &self.effects,
            self.vehicle,
            |r| self.speeds[r],
            &RotorDrive::zero(),
            z,
            &mut zd,
            (12, 4),
            self.options.rotor_acceleration,
            self.wind,
        );
        let drive_ops = take();
        let xd = M::derivative::<Counted, true>(
            self.vehicle,
            self.options,
            self.axes,
            &x,
            &t,
            &drive,
            Some(&self.effects),
        );
        let derivative_ops = take();
        zd[..12].copy_from_slice(&xd);
        (zd, [trig_ops, drive_ops, derivative_ops])
    }
}

/// Model `M`'s effects counts: one stage's motor pass and right-hand side (at `x`, the motor
/// speeds `z[12..]`), and the flops of one `ode4` step of `z`.
fn count_effects<M: LaneModel>(
    work: &EffectsWork<'_>,
    x: &[Counted; 12],
    z: &[Counted; 16],
) -> (OpCounts, OpCounts, u64) {
    let mut at_x = *z;
    at_x[..12].copy_from_slice(x);
    take();
    let (_, [_, drive, derivative]) = work.stage::<M>(&at_x);
    take();
    let mut total = OpCounts::default();
    let _ = ODE4.step_lanes(0.01, z, |_, zi| {
        let before = take();
        let (zd, [t, d, r]) = work.stage::<M>(zi);
        for ops in [before, t, d, r] {
            total.add += ops.add;
            total.mul += ops.mul;
            total.fma += ops.fma;
            total.div += ops.div;
            total.other += ops.other;
        }
        zd
    });
    let rest = take();
    (drive, derivative, total.flops() + rest.flops())
}

/// The work of each fast-kernel model, counted on one lane (see [`ModelFlops`]).
///
/// ```
/// let counts = fastrotor_dynamics::rollout::flop_counts();
/// assert_eq!(counts.len(), 3);
/// // Four stages of sines, cosines and right-hand side, and 7 x 12 fused multiply-adds.
/// assert!(counts
///     .iter()
///     .all(|m| m.rk4_step == 4 * (m.trig.flops() + m.derivative.flops()) + 7 * 12 * 2));
/// // With the effects: the motor pass too, and a state of 16 rows.
/// assert!(counts.iter().all(|m| m.effects_rk4_step
///     == 4 * (m.trig.flops() + m.effects_drive.flops() + m.effects_derivative.flops())
///         + 7 * 16 * 2));
/// ```
pub fn flop_counts() -> Vec<ModelFlops> {
    let vehicle = Vehicle::paper();
    let body = vehicle.body().expect("the paper vehicle is valid");
    let p = VehicleLanes::<Counted>::new(|_| (&body, &vehicle));
    let options = ModelOptions::default();
    let ax = SequenceAxes::new(EulerSequence::Zyx);
    let x: [Counted; 12] = std::array::from_fn(|i| Counted(0.01 * (i as f64 + 1.0)));
    let speeds = [470.0, 471.0, 472.0, 473.0].map(Counted);
    // benches/effects_cost.py's vehicle.
    let fx_vehicle = Vehicle {
        motor: Motor {
            time_constant: 0.03,
            speed_min: 0.0,
            speed_max: 900.0,
        },
        drag: Drag {
            linear: [0.25; 3],
            parasitic: [0.1, 0.1, 0.2],
            rotor: [1e-4, 1e-4],
        },
        ..vehicle.clone()
    };
    let fx_work = EffectsWork {
        vehicle: &p,
        options: &options,
        axes: &ax,
        effects: EffectLanes::<Counted>::new(|_| &fx_vehicle),
        speeds,
        wind: [1.0, 0.5, 0.1].map(Counted),
    };
    let z: [Counted; 16] = std::array::from_fn(|i| {
        if i < 12 {
            x[i]
        } else {
            Counted(460.0 + i as f64)
        }
    });
    ModelKind::ALL
        .into_iter()
        .map(|model| {
            take();
            let t = Trig::of([x[3], x[4], x[5]]);
            let trig = take();
            let d = mix(&p.rotors, |i| speeds[i], |_| Counted(0.0), false);
            let mixer = take();
            let _ = match model {
                ModelKind::NewtonEuler => NewtonEulerLanes::derivative::<Counted, false>(
                    &p, &options, &ax, &x, &t, &d, None,
                ),
                ModelKind::EulerLagrange => EulerLagrangeLanes::derivative::<Counted, false>(
                    &p, &options, &ax, &x, &t, &d, None,
                ),
                ModelKind::RevisedEulerLagrange => {
                    RevisedEulerLagrangeLanes::derivative::<Counted, false>(
                        &p, &options, &ax, &x, &t, &d, None,
                    )
                }
                // ModelKind::ALL, the lane models, leaves it out.
                ModelKind::NewtonEulerQuat => unreachable!("no lane model"),
            };
            let derivative = take();
            let _ = match model {
                ModelKind::NewtonEuler => NewtonEulerLanes::q_from_native(&ax, &x, &t),
                ModelKind::EulerLagrange => EulerLagrangeLanes::q_from_native(&ax, &x, &t),
                ModelKind::RevisedEulerLagrange => {
                    RevisedEulerLagrangeLanes::q_from_native(&ax, &x, &t)
                }
                ModelKind::NewtonEulerQuat => unreachable!("no lane model"),
            };
            let to_q = take();
            // One step as the kernels take it: the stage loop, each stage's sines and cosines
            // (stage 1's serve the sample checks too) and right-hand side.
            let _ = ODE4.step_lanes(0.01, &x, |_, xi| {
                let t = Trig::of([xi[3], xi[4], xi[5]]);
                match model {
                    ModelKind::NewtonEuler => NewtonEulerLanes::derivative::<Counted, false>(
                        &p, &options, &ax, xi, &t, &d, None,
                    ),
                    ModelKind::EulerLagrange => EulerLagrangeLanes::derivative::<Counted, false>(
                        &p, &options, &ax, xi, &t, &d, None,
                    ),
                    ModelKind::RevisedEulerLagrange => {
                        RevisedEulerLagrangeLanes::derivative::<Counted, false>(
                            &p, &options, &ax, xi, &t, &d, None,
                        )
                    }
                    ModelKind::NewtonEulerQuat => unreachable!("no lane model"),
                }
            });
            let rk4_step = take().flops();
            let (effects_drive, effects_derivative, effects_rk4_step) = match model {
                ModelKind::NewtonEuler => count_effects::<NewtonEulerLanes>(&fx_work, &x, &z),
                ModelKind::EulerLagrange => count_effects::<EulerLagrangeLanes>(&fx_work, &x, &z),
                ModelKind::RevisedEulerLagrange => {
                    count_effects::<RevisedEulerLagrangeLanes>(&fx_work, &x, &z)
                }
                ModelKind::NewtonEulerQuat => unreachable!("no lane model"),
            };
            ModelFlops {
                model,
                trig,
                derivative,
                rk4_step,
                mixer,
                to_q,
                effects_drive,
                effects_derivative,
                effects_rk4_step,
            }
        })
        .collect()
}
