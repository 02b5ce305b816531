"""gcs/live/obedience.py: a vehicle whose motion leaves what it was told is found, one that flies it is not,
and a found one rejoins when it obeys again."""
import numpy as np

from gcs.guidance import model
from gcs.guidance.envelope import Envelope
from gcs.live import obedience

ENV = Envelope(2.0, 10.0, np.radians(30.0), 3.0, 2.0, 0.5)
DT, K_PSI, K_V = 0.1, 1.0, 1.0


def fly(seconds: float, deaf_from_s=np.inf, hover_at_s=np.inf):
    """Two vehicles flying east told to turn north at 20 s; vehicle 1 flies it (the model), vehicle 2 too until
    deaf_from_s, then holds its velocity; from hover_at_s both are told to hover and do. → changes, the checks."""
    start = model.State(np.zeros((2, 2)), np.zeros(2), np.full(2, 6.0))
    pending, o = model.Delay(start, ENV.response_lag_s, history_s=5.0), obedience.Obedience(ENV, K_PSI, K_V, DT, np.ones(2, bool))
    truth, changes = start, []
    for k in range(int(seconds / DT)):
        t = k * DT
        psi = np.full(2, 0.5 * np.pi if t >= 20.0 else 0.0)
        v = np.full(2, 0.0 if t >= hover_at_s else 6.0)
        pending.give(t, psi, v)
        flown = pending.caught_up(truth, t + DT, np.full(2, DT), ENV, K_PSI, K_V, DT)
        deaf = np.array([False, t >= deaf_from_s])
        truth = model.State(flown.position_m, np.where(deaf, truth.heading_rad, flown.heading_rad),
                            np.where(t >= hover_at_s, 0.0, np.where(deaf, truth.speed_m_s, flown.speed_m_s)))
        changes += [(round(t, 1), *c) for c in o.check(t, truth, np.ones(2, bool), pending, np.full(2, t >= hover_at_s))]
    return changes, o


def test_a_vehicle_flying_its_setpoints_is_never_found():
    changes, o = fly(60.0, hover_at_s=40.0)
    assert changes == [] and (o.worst_m_s < 0.5 * o.tolerance_m_s).all()


def test_a_deaf_vehicle_is_found_within_a_few_seconds_of_its_first_ignored_turn_and_rejoins_when_it_obeys():
    changes, o = fly(60.0, deaf_from_s=15.0, hover_at_s=40.0)
    (t_found, k, uncontrolled, error, found), *rest = changes
    assert k == 1 and uncontrolled and found == 1 and 20.0 < t_found < 20.0 + 8.0, changes   # its turn at 20 s
    assert error > o.tolerance_m_s[1]
    assert [c[1:3] for c in rest] == [(1, False)] and rest[0][0] > 40.0, changes             # hovering as told

