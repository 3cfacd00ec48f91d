//! n-step returns (`sac.n_step`, docs/METHOD.md §7): one phase's transitions rewritten so that
//! each carries the discounted sum of that phase's next n rewards and the observation n steps
//! on. The learner bootstraps these with γⁿ.

use tgpo_proto::config::SacConfig;

use crate::task::env::{Episode, Transition};

/// Transition t becomes (o_t, a_t, Σ_{k<m} γᵏ r_{t+k}, o_{t+m}, d_{t+m−1}), with m = min(n,
/// steps to the phase's end): a window that reaches the end ends as the phase does. n ≤ 1
/// leaves the transitions as they are. Each keeps its own reward terms (its first step's).
pub(crate) fn phase(transitions: &[Transition], n: usize, gamma: f32) -> Vec<Transition> {
    if n <= 1 {
        return transitions.to_vec();
    }
    (0..transitions.len())
        .map(|t| {
            let mut end = (t + n).min(transitions.len());
            // A phase ends at its terminal transition; a window never reaches past one.
            if let Some(k) = transitions[t..end].iter().position(|tr| tr.terminal) {
                end = t + k + 1;
            }
            let (mut reward, mut discount) = (0.0f32, 1.0f32);
            for tr in &transitions[t..end] {
                reward += discount * tr.reward;
                discount *= gamma;
            }
            let last = &transitions[end - 1];
            Transition {
                reward,
                next_obs: last.next_obs,
                terminal: last.terminal,
                truncated: last.truncated,
                ..transitions[t].clone()
            }
        })
        .collect()
}

/// The episode's transitions as the replay stores them: both phases through [`phase`] with
/// their own discounts (`sac.gamma`, `sac.gamma_fl`).
pub(crate) fn episode(ep: &Episode, sac: &SacConfig) -> Episode {
    Episode {
        take_off: phase(&ep.take_off, sac.n_step, sac.gamma as f32),
        flight_landing: phase(&ep.flight_landing, sac.n_step, sac.gamma_fl as f32),
        summary: ep.summary.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::spaces::{Action, Observation};
    use crate::task::env::Phase;
    use tgpo_proto::terms::RewardTerms;

    fn tr(i: usize, reward: f32, terminal: bool) -> Transition {
        let mut obs = [0.0; Observation::DIM];
        obs[0] = i as f32;
        let mut next_obs = [0.0; Observation::DIM];
        next_obs[0] = (i + 1) as f32;
        Transition {
            phase: Phase::TakeOff,
            obs,
            action: [i as f32; Action::DIM],
            reward,
            next_obs,
            terminal,
            truncated: false,
            terms: RewardTerms::default(),
        }
    }

    #[test]
    fn windows_sum_discounted_rewards_and_end_with_the_phase() {
        // Five steps, rewards 1, 2, 3, 4, 10, the last terminal.
        let steps: Vec<_> =
            [1.0, 2.0, 3.0, 4.0, 10.0].iter().enumerate().map(|(i, r)| tr(i, *r, i == 4)).collect();
        let g = 0.5;
        let out = phase(&steps, 3, g);
        assert_eq!(out.len(), 5);
        // t = 0: 1 + 0.5·2 + 0.25·3, next observation o_3, not terminal.
        assert!((out[0].reward - 2.75).abs() < 1e-6);
        assert_eq!((out[0].next_obs[0], out[0].terminal), (3.0, false));
        assert_eq!(out[0].action, steps[0].action);
        // t = 2: 3 + 0.5·4 + 0.25·10 reaches the end: terminal, o_5.
        assert!((out[2].reward - 7.5).abs() < 1e-6);
        assert_eq!((out[2].next_obs[0], out[2].terminal), (5.0, true));
        // t = 4: the terminal step alone.
        assert_eq!((out[4].reward, out[4].terminal), (10.0, true));
        // n = 1 changes nothing.
        assert_eq!(phase(&steps, 1, g), steps);
    }

    #[test]
    fn a_window_stops_at_a_terminal_transition() {
        let steps = vec![tr(0, 1.0, false), tr(1, 1.0, true), tr(2, 5.0, false)];
        let out = phase(&steps, 3, 1.0);
        assert_eq!((out[0].reward, out[0].next_obs[0], out[0].terminal), (2.0, 2.0, true));
    }
}
