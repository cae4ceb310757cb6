//! What drives a task's chunks, step by step: their vehicles in lanes, their effects and winds,
//! the speeds their input gives ([`TaskSpeeds`]) and the drives mixed from them. Both task loops
//! (`task.rs` for the Euler-angle models, `lane_quat.rs` for `"ne-quat"`) advance their chunks
//! through one of these, so what an input shared by the batch, a shared vehicle or a shared
//! wind saves is written once: a step's shared part is evaluated once for the task
//! ([`TaskInputs::step`]), the rest chunk by chunk ([`TaskInputs::chunk`]).

use super::inputs::{Nodes, RotorDrive, SpeedSource, TaskSpeeds};
use super::lane_effects::{EffectLanes, WindLanes};
use super::lane_models::VehicleLanes;
use super::schedule::GROUP;
use super::task::{effect_drive_of, stage_times, Fleet, Job};
use crate::lanes::Shuffle;
use crate::scheme::{Tableau, MAX_STAGES};
use crate::vehicle::Drive;

/// Lane `l` of chunk `c` is the job's trajectory `[c][l]`: the task's `count` trajectories
/// from `first`, `w` a chunk, the last chunk's tail repeating the last trajectory.
pub(super) fn chunk_trajectories(first: usize, count: usize, w: usize) -> [[usize; 8]; GROUP] {
    std::array::from_fn(|c| std::array::from_fn(|l| first + (c * w + l).min(count - 1)))
}

/// The inputs of a task's chunks (module docs); `FX`: the kernel carries the effects of
/// docs/design.md section 7 (motors, drag, wind).
pub(super) struct TaskInputs<'a, L: Shuffle, const FX: bool> {
    /// Chunk `c`'s vehicles.
    pub vehicles: Vec<VehicleLanes<L>>,
    /// Chunk `c`'s drag and motor lanes (with the effects; else empty).
    pub effects: Vec<EffectLanes<L>>,
    /// Chunk `c`'s wind (with the effects; else empty).
    winds: Vec<WindLanes<'a, L>>,
    /// The input's speeds, evaluated step by step.
    pub speeds: TaskSpeeds<'a, L>,
    /// The stages' distinct nodes, at which the wind is evaluated.
    wind_nodes: Nodes,
    /// The wind at each stage of the current step (chunk's, or the task's if the same).
    wind: [[L; 3]; MAX_STAGES],
    /// One wind for the whole task (calm, or the same for every trajectory): evaluated once a
    /// step, not a chunk.
    same_wind: bool,
    /// The input is shared by the batch: evaluated once a step.
    shared: bool,
    /// A shared input and a shared vehicle: every chunk has the same drive, mixed once a step.
    same_drive: bool,
    /// First-order motors: the drive is the motors' (mixed in the stage), not the input's.
    motor: bool,
    /// Motor speeds in a chunk's state (0 without first-order motors).
    motor_rows: usize,
    /// The rotor accelerations enter the moments (the model option).
    with_rate: bool,
    /// The drive mixed at each node of the current step.
    drives: [RotorDrive<L>; MAX_STAGES],
    /// The stage times of the current step.
    times: [f64; MAX_STAGES],
    /// The scheme's stages.
    stages: usize,
}

impl<'a, L: Shuffle, const FX: bool> TaskInputs<'a, L, FX> {
    /// The inputs of `job`'s chunks whose lane `l` is trajectory `trajectories[c][l]`, under
    /// `source`; `motor_rows` motor speeds in a chunk's state.
    #[inline(always)]
    pub(super) fn new(
        job: &Job<'a>,
        source: &'a dyn SpeedSource,
        trajectories: &'a [[usize; 8]],
        motor_rows: usize,
    ) -> Self {
        let w = L::W;
        let first = trajectories[0][0];
        let n_rotors = job.fleet.get(first).1.n_rotors();
        let vehicles: Vec<VehicleLanes<L>> = trajectories
            .iter()
            .map(|t| VehicleLanes::new(|l| job.fleet.get(t[l])))
            .collect();
        let fx = if FX { job.effects } else { None };
        // A shared vehicle's effect lanes are the same in every chunk: built once.
        let shared_effects = match (fx, job.fleet) {
            (Some(_), Fleet::Shared(_, vehicle)) => Some(EffectLanes::<L>::new(|_| vehicle)),
            _ => None,
        };
        let (effects, winds): (Vec<EffectLanes<L>>, Vec<WindLanes<'a, L>>) = match fx {
            Some(e) => trajectories
                .iter()
                .map(|t| {
                    let mut fx = match &shared_effects {
                        Some(shared) => shared.clone(),
                        None => EffectLanes::new(|l| job.fleet.get(t[l]).1),
                    };
                    let wind = WindLanes::new(|l| e.wind(t[l]));
                    fx.calm = matches!(wind, WindLanes::Calm);
                    (fx, wind)
                })
                .unzip(),
            None => (Vec::new(), Vec::new()),
        };
        let tab = job.tableau;
        let nodes = &tab.c[..tab.stages];
        let motor = motor_rows > 0;
        // With motors the rotor accelerations are the motor's, not the input's.
        let with_rate = job.options.rotor_acceleration;
        let speeds = TaskSpeeds::new(
            source,
            trajectories,
            w,
            n_rotors,
            nodes,
            with_rate && !motor,
        );
        let shared = source.shared();
        Self {
            same_wind: WindLanes::same(&winds),
            same_drive: shared && matches!(job.fleet, Fleet::Shared(..)),
            vehicles,
            effects,
            winds,
            speeds,
            wind_nodes: Nodes::new(nodes),
            wind: [[L::splat(0.0); 3]; MAX_STAGES],
            shared,
            motor,
            motor_rows,
            with_rate,
            drives: [RotorDrive::zero(); MAX_STAGES],
            times: [0.0; MAX_STAGES],
            stages: tab.stages,
        }
    }

    /// Step `k` begins (`h` the step, `last`: no step follows sample `k`): its stage times
    /// `t_k + c_s h`, and what is the same for every chunk: a wind shared by the task, an input
    /// shared by the batch (mixed, with a shared vehicle).
    /// (Evaluating a shared input a step ahead, off the chain of the step, measured no faster.)
    #[inline(always)]
    pub(super) fn step(&mut self, tab: &Tableau, k: usize, h: f64, last: bool) {
        stage_times(tab, k, h, &mut self.times);
        if last {
            return;
        }
        let times = &self.times[..self.stages];
        if FX && self.same_wind {
            self.winds[0].at(&self.wind_nodes, k, times, &mut self.wind);
        }
        if self.shared {
            self.speeds.evaluate(0, k, times);
            if self.same_drive && !self.motor {
                self.speeds
                    .mix(&self.vehicles[0], &mut self.drives[..self.stages]);
            }
        }
    }

    /// Chunk `c`'s part of step `k`, before it is integrated: what is not shared of its speeds
    /// (evaluated), its drive (mixed) and its wind.
    #[inline(always)]
    pub(super) fn chunk(&mut self, c: usize, k: usize) {
        let times = &self.times[..self.stages];
        if !self.shared {
            self.speeds.evaluate(c, k, times);
        }
        if !self.same_drive && !self.motor {
            self.speeds
                .mix(&self.vehicles[c], &mut self.drives[..self.stages]);
        }
        if FX && !self.same_wind {
            self.winds[c].at(&self.wind_nodes, k, times, &mut self.wind);
        }
    }

    /// The drive mixed from the input for stage `i` of the current step (without first-order
    /// motors; the chunk's, after [`TaskInputs::chunk`]).
    #[inline(always)]
    pub(super) fn commanded(&self, i: usize) -> &RotorDrive<L> {
        &self.drives[self.speeds.node(i)]
    }

    /// The drive of stage `i` of chunk `c` with the effects of docs/design.md section 7, its
    /// state `z` holding the motor speeds (if any) in rows `from..` and their rates written
    /// into the same rows of `z_dot` ([`effect_drive_of`] under the chunk's wind and commands).
    #[inline(always)]
    pub(super) fn effect_drive<const D: usize>(
        &self,
        fx: &EffectLanes<L>,
        c: usize,
        i: usize,
        z: &[L; D],
        z_dot: &mut [L; D],
        from: usize,
    ) -> Drive<L> {
        let speeds = &self.speeds;
        effect_drive_of(
            fx,
            &self.vehicles[c],
            #[inline(always)]
            |r| speeds.command(i, r),
            self.commanded(i),
            z,
            z_dot,
            (from, self.motor_rows),
            self.with_rate,
            self.wind[i],
        )
    }

    /// Tells the source whether a bad speed was read: call once, when the task ends.
    #[inline(always)]
    pub(super) fn finish(&self) {
        self.speeds.finish();
    }
}
