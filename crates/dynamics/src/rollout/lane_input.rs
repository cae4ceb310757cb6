//! A [`Sinusoid`](crate::Sinusoid) input evaluated in vector lanes, for the fast kernels.
//!
//! `u_i(t) = offset_i + amplitude_i sin(omega_i t + phase_i)` and
//! `u_dot_i(t) = (amplitude_i omega_i) cos(omega_i t + phase_i)`, with the operations of
//! `input.rs` in the same order (so the same roundings) and the vectorized [`sin_cos`] (< 2 ulp)
//! for the C library's sine. A sinusoid shared by the batch has its rotors packed into the
//! lanes (rotor `i` in lane `i % W` of group `i / W`: one `sin_cos` per group and stage time,
//! then broadcast); per-trajectory sinusoids have one trajectory per lane. Both give the same
//! bits, as [`sin_cos`] is exact per lane.

// Hot loops index on purpose (see `lanes.rs`): iterator adaptors may stay out of line.
#![allow(clippy::needless_range_loop)]

use super::lanes::{sin_cos, Shuffle};

/// One rotor's sinusoid: offset, amplitude, omega, phase, `amplitude * omega`.
pub type SineParams = [f64; 5];

/// Sinusoid parameters in lanes.
#[derive(Clone, Debug)]
pub struct SineLanes<L: Shuffle> {
    /// Per group: the five [`SineParams`] in lanes.
    groups: Vec<[L; 5]>,
    /// Rotors packed into lanes (a shared input), or one trajectory per lane.
    packed: bool,
}

impl<L: Shuffle> SineLanes<L> {
    /// A sinusoid shared by every lane: `rotors[i]` for rotor `i`.
    pub fn shared(rotors: &[SineParams]) -> Self {
        let n = rotors.len();
        let groups = (0..n.div_ceil(L::W))
            .map(|g| {
                // Lanes past the last rotor repeat it (they are never read).
                std::array::from_fn(|k| L::from_fn(|l| rotors[(g * L::W + l).min(n - 1)][k]))
            })
            .collect();
        Self {
            groups,
            packed: true,
        }
    }

    /// One sinusoid per lane: `lanes[l][i]` for rotor `i` of lane `l`.
    pub fn per_lane(lanes: &[Vec<SineParams>]) -> Self {
        let n = lanes[0].len();
        let groups = (0..n)
            .map(|i| std::array::from_fn(|k| L::from_fn(|l| lanes[l.min(lanes.len() - 1)][i][k])))
            .collect();
        Self {
            groups,
            packed: false,
        }
    }

    /// `speeds[s * n + i]` (and `rates`, if `with_rate`) of rotor `i` at stage time
    /// `times[s]`.
    #[inline(always)]
    pub fn eval(
        &self,
        n: usize,
        times: &[f64],
        with_rate: bool,
        speeds: &mut [L],
        rates: &mut [L],
    ) {
        for (s, &t) in times.iter().enumerate() {
            let row = s * n;
            if s > 0 && t == times[s - 1] {
                // Equal stage times (ode4's two midpoints): the same speeds.
                speeds.copy_within(row - n..row, row);
                if with_rate {
                    rates.copy_within(row - n..row, row);
                }
                continue;
            }
            let t = L::splat(t);
            for (g, p) in self.groups.iter().enumerate() {
                let (sin, cos) = sin_cos(p[2] * t + p[3]);
                let u = p[0] + p[1] * sin;
                let u_dot = p[4] * cos;
                if self.packed {
                    for l in 0..L::W.min(n - g * L::W) {
                        speeds[row + g * L::W + l] = u.broadcast(l);
                        if with_rate {
                            rates[row + g * L::W + l] = u_dot.broadcast(l);
                        }
                    }
                } else {
                    speeds[row + g] = u;
                    if with_rate {
                        rates[row + g] = u_dot;
                    }
                }
            }
        }
    }
}
