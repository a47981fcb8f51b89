"""The MQTT message schema and the drift-free schedule, without a broker."""

import dataclasses
import json

import pytest

from mowerlib.mqtt import schema
from mowerlib.mqtt.commands import CommandValidator, SessionTable, VelocityLimits
from mowerlib.mqtt.schema import Rejected
from mowerlib.mqtt.transport import Ticker, parse_broker
from mowerlib.reality import load_reality

NOW = 1_000_000.0


def cmd(**over):
    fields = {"schema": 2, "session": "s1", "seq": 1, "sent_at": NOW, "v": 0.1, "omega": 0.2}
    fields.update(over)
    return json.dumps(fields).encode()


def validator(**options):
    """A validator whose session table has `s1` in force, as after the controller's
    `online` status."""
    sessions = SessionTable()
    sessions.announce("s1")
    return CommandValidator(sessions=sessions, **options)


def reason(validator, payload, now=NOW):
    with pytest.raises(Rejected) as info:
        validator.validate(payload, now=now)
    return info.value.reason


@pytest.mark.parametrize(
    "payload, expected",
    [
        (b"{not json", "malformed_json"),
        (b"\xff\xfe{}", "not_utf8"),
        (b"[1, 2]", "not_object"),
        (b'"hello"', "not_object"),
        (cmd(schema=1), "bad_schema_version"),
        (cmd(schema=3), "bad_schema_version"),
        (cmd(schema=True), "bad_schema_version"),
        (cmd(schema=2.0), "bad_schema_version"),
        (cmd(session="s1\n"), "bad_value"),
        (cmd(sent_at=10**400), "number_too_long"),
        (cmd(v=-(10**400)), "number_too_long"),
        (cmd(seq=10**20), "number_too_long"),
        (cmd(session="s9"), "unknown_session"),
        (cmd(seq=1001), "seq_jump"),
        (cmd(seq=2**53), "seq_jump"),
        (json.dumps({"session": "s1"}).encode(), "bad_schema_version"),
        (cmd(turbo=True), "unknown_fields"),
        (
            json.dumps({"schema": 2, "session": "s1", "seq": 1, "v": 0.1}).encode(),
            "missing_fields",
        ),  # fmt: skip
        (cmd(v="0.1"), "bad_type"),
        (cmd(v=True), "bad_type"),
        (cmd(seq=1.0), "bad_type"),
        (cmd(seq=-1), "bad_value"),
        (cmd(session="a/b"), "bad_value"),
        (cmd(session=""), "bad_value"),
        (cmd().replace(b"0.1", b"NaN"), "not_finite"),
        (cmd().replace(b"0.1", b"Infinity"), "not_finite"),
        (cmd().replace(b"0.1", b"-Infinity"), "not_finite"),
        (cmd().replace(b"0.1", b"1e999"), "not_finite"),
        (b'{"schema": 1, "schema": 1}', "duplicate_field"),
        (cmd(session="x" * 2000), "too_large"),
        (b"[" * 100_000, "too_large"),
        (cmd(sent_at=NOW - 0.3), "stale"),
        (cmd(sent_at=NOW + 0.1), "from_future"),
    ],
)
def test_every_bad_command_is_rejected_with_its_reason(payload, expected):
    assert expected in schema.REASONS
    assert reason(validator(), payload) == expected


def test_deep_nesting_is_malformed_not_a_crash():
    deep = b"[" * 900 + b"]" * 900
    assert reason(validator(max_bytes=10_000), deep) in ("malformed_json", "not_object")


@pytest.mark.parametrize("digits", [20, 400, 4000, 5000])
def test_integer_literals_of_any_length_are_rejected_with_a_reason(digits):
    """Python refuses int literals above 4300 digits with a ValueError, and float() of a
    400-digit int overflows: neither may escape as anything but `Rejected`."""
    literal = "9" * digits
    for field in ("sent_at", "v", "omega", "seq"):
        text = json.dumps({**json.loads(cmd()), field: 0})
        text = text.replace(f'"{field}": 0', f'"{field}": {literal}')
        got = reason(validator(max_bytes=10_000), text.encode())
        assert got in ("number_too_long", "malformed_json", "too_large"), (field, got)
    estop = f'{{"schema": 2, "action": "stop", "sent_at": {literal}}}'
    with pytest.raises(Rejected):
        schema.parse_estop(estop, max_bytes=10_000)


def test_replay_and_sessions():
    val = validator()
    assert val.validate(cmd(seq=5), now=NOW).command.seq == 5
    assert reason(val, cmd(seq=5)) == "replayed"
    assert reason(val, cmd(seq=3)) == "replayed"
    assert val.validate(cmd(seq=6), now=NOW).command.seq == 6
    # a command cannot start a session: only the controller's announcement can
    assert reason(val, cmd(session="s2", seq=1)) == "unknown_session"
    assert val.sessions.current == "s1"
    # a newly announced session takes over with its own numbering ...
    assert val.sessions.announce("s2")
    assert val.validate(cmd(session="s2", seq=1), now=NOW).command.session == "s2"
    # ... and the old one may not come back, by command or by announcement, ever
    assert reason(val, cmd(session="s1", seq=99)) == "retired_session"
    with pytest.raises(Rejected, match="retired_session"):
        val.sessions.announce("s1")
    for k in range(3, 40):  # many sessions later, still never (no bounded memory of them)
        val.sessions.announce(f"s{k}")
    assert reason(val, cmd(session="s1", seq=100)) == "retired_session"
    assert reason(val, cmd(session="s2", seq=2)) == "retired_session"
    # a rejected (stale) command does not advance the sequence
    assert reason(val, cmd(session="s39", seq=2, sent_at=NOW - 5)) == "stale"
    assert val.validate(cmd(session="s39", seq=2), now=NOW).command.seq == 2
    # a session that went offline is over
    assert val.sessions.end("s39") and val.sessions.current == ""
    assert reason(val, cmd(session="s39", seq=3)) == "retired_session"


def test_sequence_numbers_are_bounded_per_step():
    val = validator()
    assert val.validate(cmd(seq=1000), now=NOW).command.seq == 1000
    assert val.validate(cmd(seq=2000), now=NOW).command.seq == 2000
    assert reason(val, cmd(seq=3001)) == "seq_jump"
    assert val.validate(cmd(seq=2001), now=NOW).command.seq == 2001  # the session lives on


def test_age_check_can_be_off_for_unsynchronised_clocks():
    val = validator(max_age_s=None)
    assert val.validate(cmd(sent_at=NOW - 3600), now=NOW).age_s == pytest.approx(3600)


def test_clamping_to_limits_and_exact_pass_through():
    val = validator(limits=VelocityLimits(v_min_m_s=-0.1, v_max_m_s=0.3, omega_max_rad_s=1.0))
    ok = val.validate(cmd(seq=1, v=50.0, omega=-9.0), now=NOW)
    assert (ok.v, ok.omega, ok.clamped) == (0.3, -1.0, True)
    ok = val.validate(cmd(seq=2, v=-2, omega=9), now=NOW)
    assert (ok.v, ok.omega, ok.clamped) == (-0.1, 1.0, True)
    tricky = 0.1 + 0.2  # 0.30000000000000004: just above 0.3, clamped
    ok = val.validate(cmd(seq=3, v=tricky, omega=0.6), now=NOW)
    assert ok.clamped and ok.v == 0.3
    ok = val.validate(cmd(seq=4, v=0.2, omega=-0.6), now=NOW)
    assert (ok.v, ok.omega, ok.clamped) == (0.2, -0.6, False)
    with pytest.raises(ValueError, match="limits must contain zero"):
        VelocityLimits(v_min_m_s=0.1)


def test_messages_round_trip_exactly():
    pose = (0.1 + 0.2, -1 / 3, 2.0**-40)  # floats that do not print short
    reset = schema.SimReset("reset", "s1", 3, NOW, pose, [7, 3], load_reality("default"))
    back = schema.parse_sim(schema.encode(reset))
    assert back == reset and back.pose == pose and back.reality == load_reality("default")
    stop = schema.SimStop("stop", "s1", 3, NOW)
    assert schema.parse_sim(schema.encode(stop)) == stop
    status = schema.Status("controller", "offline", "controller-m1", "s1", NOW)
    assert schema.parse_status(schema.encode(status)) == status
    state = schema.State("m1", 4, NOW, "lockstep", "step", 2, 7, pose, 0.1, 0.0, False, "",
                         False, True, "s1", 9, NOW, 9, 1, {"stale": 2})  # fmt: skip
    assert schema.parse_state(schema.encode(state)) == state
    assert schema.parse_estop(schema.encode(schema.Estop("release", NOW))).action == "release"


def test_sim_reset_checks_its_reality_and_seed():
    reset = schema.SimReset("reset", "s1", 1, NOW, (0, 0, 0), 1, load_reality("ideal"))
    data = json.loads(schema.encode(reset))
    bad_reality = {**data, "reality": {**data["reality"], "velocity_noise": -1}}
    with pytest.raises(Rejected, match="bad_value"):
        schema.parse_sim(json.dumps(bad_reality))
    extra = {**data, "reality": {**data["reality"], "warp": 1}}
    with pytest.raises(Rejected, match="unknown_fields"):
        schema.parse_sim(json.dumps(extra))
    with pytest.raises(Rejected, match="bad_type"):
        schema.parse_sim(json.dumps({**data, "seed": "7"}))
    with pytest.raises(Rejected, match="bad_value"):
        schema.parse_sim(json.dumps({**data, "op": "teleport"}))
    with pytest.raises(Rejected, match="bad_type"):
        schema.parse_sim(json.dumps({**data, "pose": [0, 0]}))
    # levels no mower has: refused on the wire, before any simulation step
    for key, value in [("gain_error", 1e6), ("velocity_noise", 50.0), ("latency_steps", 10**6),
                       ("deadband_m_s", 3.0)]:  # fmt: skip
        wild = {**data, "reality": {**data["reality"], key: value}}
        with pytest.raises(Rejected, match="bad_value"):
            schema.parse_sim(json.dumps(wild))
    huge = json.dumps(data).replace('"gain_error": 0.0', '"gain_error": ' + "9" * 400)
    with pytest.raises(Rejected, match="number_too_long"):
        schema.parse_sim(huge)


def test_topics_and_ids():
    t = schema.Topics("m1")
    assert (t.cmd, t.state, t.estop, t.sim) == ("mower/m1/cmd", "mower/m1/state",
                                                "mower/m1/estop", "mower/m1/sim")  # fmt: skip
    assert t.estop_release == "mower/m1/estop/release"
    assert t.status_controller == "mower/m1/status/controller"
    for bad in ("", "a/b", "+", "#", "x" * 33, "m1\n"):
        with pytest.raises(ValueError, match="mower id"):
            schema.Topics(bad)
    assert parse_broker("127.0.0.1:1884") == ("127.0.0.1", 1884)
    assert parse_broker("broker.local") == ("broker.local", 1883)
    with pytest.raises(ValueError, match="HOST:PORT"):
        parse_broker("host:99999")


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_ticker_deadlines_do_not_drift_and_late_ticks_keep_their_stamps(monkeypatch):
    clock = FakeClock()
    ticker = Ticker(0.2, clock=clock, wall=lambda: 5000.0)
    monkeypatch.setattr("time.sleep", lambda s: setattr(clock, "t", clock.t + s))
    for k in range(1, 6):
        tick = ticker.wait()
        assert tick.deadline == pytest.approx(100.0 + 0.2 * k, abs=1e-12)
        clock.t += 0.07  # each tick's work costs 70 ms: the schedule does not move
    clock.t += 2.0  # a stall (SIGSTOP): the missed ticks run at once with their own stamps
    late = [ticker.wait() for _ in range(3)]
    assert [t.wall_time for t in late] == pytest.approx([5001.2, 5001.4, 5001.6])
    assert all(t.late_s > 1.0 for t in late)


def test_reality_field_set_is_what_the_schema_sends():
    fields = {f.name for f in dataclasses.fields(load_reality("default"))}
    reset = schema.SimReset("reset", "s1", 1, NOW, (0, 0, 0), 1, load_reality("default"))
    assert set(json.loads(schema.encode(reset))["reality"]) == fields
    assert set(schema.REALITY_WIRE_LIMITS) == fields  # every field has its wire bound


MOWER_SIDE = ("mowerlib.mqtt.node", "mowerlib.mqtt.schema", "mowerlib.mqtt.commands",
              "mowerlib.mqtt.mower_cli", "mowerlib.mqtt.transport")  # fmt: skip
HEAVY = ("cv2", "gymnasium", "torch", "matplotlib", "pandas")  # numpy is allowed


def test_the_mower_side_imports_only_paho_and_the_standard_library():
    """What a Raspberry Pi with a real motor driver needs: importing the node, the schema
    and the command checks must not pull in the simulator's stack. A subprocess with an
    import hook that refuses the heavy packages proves it (a Pi would not have them)."""
    import subprocess
    import sys

    probe = f"""
import sys
HEAVY = {HEAVY!r}
class Refuse:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in HEAVY:
            raise ImportError(f"the mower side imported {{name}}")
sys.meta_path.insert(0, Refuse())
for module in {MOWER_SIDE!r}:
    __import__(module)
print(sorted(m for m in sys.modules if m.split(".")[0] in HEAVY))
"""
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == "[]"


def test_docking_messages_round_trip_and_bad_ones_are_rejected():
    request = schema.DockRequest("r1", "dock", NOW)
    assert schema.parse_dock_request(schema.encode(request)) == request
    feedback = schema.DockFeedback("r1", "retry", 1, 12.4, NOW)
    assert schema.parse_dock_feedback(schema.encode(feedback)) == feedback
    result = schema.DockResult("r1", False, "failed_to_charge", 2, 40.0, "no contact", NOW)
    assert schema.parse_dock_result(schema.encode(result)) == result
    bad = [({"action": "park"}, "bad_value"), ({"request_id": "a/b"}, "bad_value"),
           ({"sent_at": "now"}, "bad_type"), ({"extra": 1}, "unknown_fields")]
    for change, why in bad:
        payload = {**json.loads(schema.encode(request)), **change}
        with pytest.raises(Rejected, match=why):
            schema.parse_dock_request(json.dumps(payload))
    with pytest.raises(Rejected, match="bad_value"):
        schema.parse_dock_result(schema.encode(result).replace(b"failed_to_charge", b"oops"))
