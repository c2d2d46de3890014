"""The rules of an episode (docs/model.md §2, §5, §6), each written once, called by every driver.

The physics of one step is ``step``'s (sensing, the network, the flight); what happens around it
is here: how a MAV's flight ends and the code it ends with, when its energy is spent, what a hit
does to the episode (and to the team's target, damaged for a window of steps), when an episode is
over, how long it ran, which MAVs' distances count in the fitness, and when the evasive target
detects its MAV. The scalar drivers (``episode``), the SIMD lanes (``lanes``), the per-step entry
point of the envs (``stepper``) and the recording all call these functions, so a rule edited here
reaches every driver; a driver says how episodes are laid out and scheduled, not what happens in
them. Each function is a few comparisons on scalars, branch-free where the lanes need it
(``a if c else b`` on values both sides have computed), and inlined.
"""

from __future__ import annotations

from numba import njit

# How a MAV's epoch ended (docs/model.md §5).
FLYING, HIT, FIRED_AWAY, LEFT_BOX, OUT_OF_ENERGY, CRASHED = 0, 1, 2, 3, 4, 5
ENDING_NAMES = ("still_flying", "success", "fired_away", "left_box", "out_of_energy", "crashed")
# How an episode ended (docs/model.md §6.3; static and evasive use FAIL and SUCCESS only).
FAIL, HALF_SUCCESS, SUCCESS = 0, 1, 2


@njit(cache=True, forceinline=True, error_model="numpy")
def fire_ending(d, radius):
    """The end unit fired at distance d from the target's centre: a hit within the target's radius,
    else a shot fired away (docs/model.md §2, §5). The MAV does not move on that step."""
    return HIT if d <= radius else FIRED_AWAY


@njit(cache=True, forceinline=True, error_model="numpy")
def out_of_energy(moves, max_steps):
    """A MAV spends one unit of energy per move and starts with ``max_steps`` (docs/model.md §2, §5)."""
    return moves >= max_steps


@njit(cache=True, forceinline=True, error_model="numpy")
def move_ending(crashed, left_box, spent):
    """How a move ends the MAV's flight, in the order the checks run (docs/model.md §5, §11): a crash
    into a building or the ground, leaving the box, energy spent; FLYING if none."""
    return CRASHED if crashed else (LEFT_BOX if left_box else (OUT_OF_ENERGY if spent else FLYING))


@njit(cache=True, forceinline=True, error_model="numpy")
def hit_outcome(team, damaged):
    """The episode's outcome after a hit (docs/model.md §6.1-§6.3): a lone MAV succeeds; a team
    succeeds with a hit on a damaged target, and a first hit half-succeeds (and damages it)."""
    return SUCCESS if (damaged or not team) else HALF_SUCCESS


@njit(cache=True, forceinline=True, error_model="numpy")
def damage_wears_off(damaged, t, damaged_at, damage_steps):
    """The team's target, damaged at step ``damaged_at``, is whole again at the start of step t once
    ``damage_steps`` steps have passed (docs/model.md §6.3)."""
    return damaged and t - damaged_at >= damage_steps


@njit(cache=True, forceinline=True, error_model="numpy")
def episode_goes_on(t, max_steps, n_flying, outcome):
    """An episode goes on into step t while energy is left, a MAV flies and it has not succeeded
    (docs/model.md §6.3; a lone MAV's episode ends with its flight)."""
    return t < max_steps and n_flying > 0 and outcome != SUCCESS


@njit(cache=True, forceinline=True, error_model="numpy")
def single_length(moves, ending):
    """The steps a single-MAV episode ran: its moves, and the step on which the end unit fired."""
    return moves + 1 if (ending == HIT or ending == FIRED_AWAY) else moves


@njit(cache=True, forceinline=True, error_model="numpy")
def single_outcome(ending):
    """A single-MAV episode succeeds with a hit (docs/model.md §6.1, §6.2)."""
    return SUCCESS if ending == HIT else FAIL


@njit(cache=True, forceinline=True, error_model="numpy")
def counts_alpha(ending):
    """Whether a MAV's d_start - d_end counts in the fitness: not after leaving the box, running out
    of energy or crashing (docs/model.md §6.1, §11), where alpha is 0."""
    return ending != LEFT_BOX and ending != OUT_OF_ENERGY and ending != CRASHED


@njit(cache=True, forceinline=True, error_model="numpy")
def detects(d, detection_radius, detected, u, detection_probability):
    """Whether the evasive target has detected its MAV after its turn (docs/model.md §6.2): never
    beyond the radius; within it, once detected it stays so, else it detects with the probability
    (``u`` the epoch's uniform of this step, ``step.epoch_uniform``)."""
    return d <= detection_radius and (detected or u < detection_probability)
