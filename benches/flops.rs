//! Floating-point work of one step of the fast kernels, counted, not estimated by hand:
//! `cargo bench --bench flops` prints what `fastrotor_dynamics::rollout::flop_counts` counts by
//! running the kernels' own generic code on a one-lane vector that counts its operations (see
//! `crates/dynamics/src/rollout/flop_count.rs`): per derivative and per RK4 step of each model
//! (a fused multiply-add is 2 flops; negations, comparisons, blends and bit operations are
//! listed apart, not counted as flops). Multiply by steps/s to get the achieved flop rate.
use fastrotor_dynamics::rollout::flop_counts;

fn main() {
    // `cargo bench` passes --bench; nothing to parse.
    println!(
        "Floating-point work per lane (one trajectory) of the fast kernels, paper vehicle, ode4:"
    );
    println!(
        "{:<6} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "model", "sin_cos x3", "rhs", "RK4 step", "mixer", "to q"
    );
    // One step of one trajectory: 4 stages of (sin_cos, rhs) and 3 + 4 stage combinations of
    // 12 fused multiply-adds. Not per trajectory: the mixer (with a shared input and vehicle it
    // runs once per distinct node and step for a whole task of trajectories; per trajectory, 3
    // times a step under ode4) and the conversion of a stored sample to q (none with
    // record='final'), listed apart; the singularity and finiteness checks are not counted.
    let counts = flop_counts();
    for m in &counts {
        let rhs = m.derivative;
        println!(
            "{:<6} {:>10} {:>10} {:>10} {:>10} {:>10}   (rhs: {} add, {} mul, {} fma, {} div; {} other)",
            m.model.name(),
            m.trig.flops(),
            rhs.flops(),
            m.rk4_step,
            m.mixer.flops(),
            m.to_q.flops(),
            rhs.add,
            rhs.mul,
            rhs.fma,
            rhs.div,
            rhs.other
        );
    }
    // Issue 10's cost goal: the effects kernel (benches/effects_cost.py's vehicle: first-order
    // motors, linear, parasitic and rotor drag, wind) per stage and per step, against the ideal.
    println!();
    println!("With every effect on (16-row state [x, u], motor pass per chunk and stage):");
    println!(
        "{:<6} {:>12} {:>12} {:>10} {:>14}",
        "model", "motor pass", "rhs + drag", "RK4 step", "step / ideal"
    );
    for m in &counts {
        let (d, r) = (m.effects_drive, m.effects_derivative);
        println!(
            "{:<6} {:>12} {:>12} {:>10} {:>13.2}x   (motor pass: {} add, {} mul, {} fma, {} other; rhs: {} add, {} mul, {} fma, {} div, {} other)",
            m.model.name(),
            d.flops(),
            r.flops(),
            m.effects_rk4_step,
            m.effects_rk4_step as f64 / m.rk4_step as f64,
            d.add,
            d.mul,
            d.fma,
            d.other,
            r.add,
            r.mul,
            r.fma,
            r.div,
            r.other
        );
    }
}
