"""E2E as AUTOSAR specifies it: the profile 2 check (INITIAL, SYNC, NONEWDATA, REPEATED with
MaxNoNewOrRepeatedData, WRONGSEQUENCE with SyncCounterInit), the E2E state machine's window
thresholds, their configuration from DBC attributes, and the receiver using both."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from espsim.dbc import DBC_PATH, Codec, MessageStatus, NetworkDefinitionError, Transmitter
from espsim.dbc.e2e import P02CheckState, P02Status, Profile2
from espsim.dbc.e2e_sm import PROFILE_STATUS, ProfileStatus, SmCheckState, SmConfig, SmState
from espsim.dbc.raw import with_bit_flipped, with_crc_corrupted

SAS = "SAS_SteeringAngle"
SAS_ID = 176
IDS = tuple(range(16))
OK, ERROR = ProfileStatus.OK, ProfileStatus.ERROR


def _codec(tmp_path: Path, **attributes: int) -> Codec:
    """The packaged DBC with message attributes set on SAS_SteeringAngle."""
    text = DBC_PATH.read_text()
    lines = "".join(f'BA_ "{name}" BO_ {SAS_ID} {value};\n' for name, value in attributes.items())
    path = tmp_path / "e2e.dbc"
    path.write_text(text.rstrip("\n") + "\n" + lines)
    return Codec(path)


def _sas(tx: Transmitter) -> object:
    return tx.encode(
        SAS, {"SAS_Valid": 1, "SAS_SteeringWheelAngle": 1.0, "SAS_SteeringWheelSpeed": 0.0}
    )


def _frame(state: P02CheckState, config: Profile2, counter: int, crc_ok: bool = True) -> P02Status:
    state.new_data_available = True
    return state.check(config, crc_ok, counter % 16)


def _no_data(state: P02CheckState, config: Profile2) -> P02Status:
    state.new_data_available = False
    return state.check(config, False, 0)


# -- the profile 2 check --------------------------------------------------------------------
def test_the_first_valid_frame_is_initial_and_a_wrong_crc_before_it_does_not_count() -> None:
    config, state = Profile2(IDS), P02CheckState()
    assert state.status is P02Status.NONEWDATA  # as E2E_P02CheckInit leaves it
    assert _frame(state, config, 7, crc_ok=False) is P02Status.WRONGCRC
    assert _frame(state, config, 8) is P02Status.INITIAL
    assert _frame(state, config, 9) is P02Status.OK


@pytest.mark.parametrize("init", [0, 1, 2, 5, 14])
def test_max_delta_counter_init_widens_by_one_per_check(init: int) -> None:
    """AUTOSAR's example: MaxDeltaCounterInit 1 after counter 1 accepts 2 and 3, not 4; each
    check without new data widens the tolerance by one more."""
    config = Profile2(IDS, max_delta_counter_init=init, max_no_new_or_repeated_data=14)
    for delta in range(1, 16):
        for missed in range(3):
            state = P02CheckState()
            _frame(state, config, 0)
            for _ in range(missed):
                _no_data(state, config)
            result = _frame(state, config, delta)
            accepted = delta <= min(15, init + 1 + missed)
            expected = P02Status.OK if delta == 1 else P02Status.OKSOMELOST
            assert result is (expected if accepted else P02Status.WRONGSEQUENCE), (delta, missed)
            if accepted:
                assert state.lost_data == delta - 1


@pytest.mark.parametrize("sync", [0, 1, 2, 3, 6])
@pytest.mark.parametrize("jump", [5, 8, 12])
def test_a_spliced_frame_with_a_jumped_counter_is_followed_by_sync_frames(
    sync: int, jump: int
) -> None:
    """The spliced frame's own continuation is SYNC for SyncCounterInit frames (never OK
    right after the jump); with SyncCounterInit 0 the check keeps its last valid counter."""
    config = Profile2(IDS, max_delta_counter_init=1, sync_counter_init=sync)
    state = P02CheckState()
    for counter in range(4):
        _frame(state, config, counter)
    spliced = 3 + jump
    assert _frame(state, config, spliced) is P02Status.WRONGSEQUENCE
    after = [_frame(state, config, spliced + k) for k in range(1, sync + 2)]
    if sync == 0:  # no resynchronisation: the forged sequence stays wrong
        assert all(r is P02Status.WRONGSEQUENCE for r in after[:1])
    else:
        assert after == [P02Status.SYNC] * sync + [P02Status.OK]


@pytest.mark.parametrize("limit", [0, 1, 2, 5])
@pytest.mark.parametrize("kind", ["repeated", "no new data"])
def test_repeated_and_no_new_data_count_against_max_no_new_or_repeated_data(
    limit: int, kind: str
) -> None:
    for gaps in range(limit + 3):
        config = Profile2(IDS, max_no_new_or_repeated_data=limit, sync_counter_init=2)
        state = P02CheckState()
        _frame(state, config, 0)
        _frame(state, config, 1)
        for _ in range(gaps):
            got = _frame(state, config, 1) if kind == "repeated" else _no_data(state, config)
            assert got is (P02Status.REPEATED if kind == "repeated" else P02Status.NONEWDATA)
        assert state.no_new_or_repeated_data_counter == gaps
        result = _frame(state, config, 2)
        if gaps <= limit:
            assert result is P02Status.OK, gaps
        else:  # resynchronisation: SYNC now and for SyncCounterInit more frames
            assert result is P02Status.SYNC, gaps
            assert [_frame(state, config, c) for c in (3, 4, 5)] == [
                P02Status.SYNC,
                P02Status.SYNC,
                P02Status.OK,
            ]
        assert state.no_new_or_repeated_data_counter == 0


def test_profile2_configuration_ranges() -> None:
    with pytest.raises(ValueError, match=r"max_delta_counter_init must be 0\.\.15"):
        Profile2(IDS, max_delta_counter_init=16)
    with pytest.raises(ValueError, match=r"max_no_new_or_repeated_data must be 0\.\.14"):
        Profile2(IDS, max_no_new_or_repeated_data=15)
    with pytest.raises(ValueError, match=r"sync_counter_init must be 0\.\.15"):
        Profile2(IDS, sync_counter_init=-1)


# -- the state machine ----------------------------------------------------------------------
CONFIGS = [
    SmConfig(),
    SmConfig(3, 1, 0, 1, 0, 1, 0),
    SmConfig(5, 2, 1, 3, 1, 4, 0),
    SmConfig(8, 3, 2, 4, 2, 6, 1),
    SmConfig(4, 4, 3, 2, 3, 3, 1),
]


def _valid(config: SmConfig) -> SmCheckState:
    """A state machine in VALID with a window full of OK."""
    sm = SmCheckState(config)
    sm.check(ProfileStatus.WRONGSEQUENCE, config)  # INITIAL: NODATA -> INIT
    for _ in range(config.window_size):
        sm.check(OK, config)
    assert sm.state is SmState.VALID and sm.ok_count == config.window_size
    return sm


@pytest.mark.parametrize("config", CONFIGS, ids=str)
def test_init_becomes_valid_after_min_ok_state_init_ok_results(config: SmConfig) -> None:
    sm = SmCheckState(config)
    assert sm.state is SmState.NODATA
    assert sm.check(ERROR, config) is SmState.NODATA  # errors and no data keep NODATA
    assert sm.check(ProfileStatus.NONEWDATA, config) is SmState.NODATA
    assert sm.check(ProfileStatus.WRONGSEQUENCE, config) is SmState.INIT
    for k in range(1, config.min_ok_state_init + 1):
        state = sm.check(OK, config)
        assert state is (SmState.VALID if k >= config.min_ok_state_init else SmState.INIT), k


@pytest.mark.parametrize("config", CONFIGS, ids=str)
def test_init_becomes_invalid_after_more_than_max_error_state_init_errors(
    config: SmConfig,
) -> None:
    sm = SmCheckState(config)
    sm.check(ProfileStatus.WRONGSEQUENCE, config)
    switch = config.max_error_state_init + 1
    if switch > config.window_size:
        pytest.skip("the window cannot hold that many errors")
    for k in range(1, switch + 1):
        state = sm.check(ERROR, config)
        assert state is (SmState.INVALID if k == switch else SmState.INIT), k


@pytest.mark.parametrize("config", CONFIGS, ids=str)
@pytest.mark.parametrize("bad", [ERROR, ProfileStatus.REPEATED, ProfileStatus.NONEWDATA])
def test_valid_becomes_invalid_exactly_where_the_window_says(
    config: SmConfig, bad: ProfileStatus
) -> None:
    """From a window full of OK, each bad result replaces one OK: an error counts against
    MaxErrorStateValid and lowers OkCount; REPEATED and NONEWDATA only lower OkCount."""
    sm = _valid(config)
    w = config.window_size
    by_ok = w - config.min_ok_state_valid + 1  # OkCount falls below MinOkStateValid
    by_error = config.max_error_state_valid + 1 if bad is ERROR else w + 1
    switch = min(by_ok, by_error)
    if switch > w:
        pytest.skip("this configuration stays VALID with a window of such results")
    for k in range(1, switch + 1):
        state = sm.check(bad, config)
        assert state is (SmState.INVALID if k == switch else SmState.VALID), k


@pytest.mark.parametrize("config", CONFIGS, ids=str)
def test_invalid_becomes_valid_exactly_where_the_window_says(config: SmConfig) -> None:
    sm = SmCheckState(config)
    sm.check(ProfileStatus.WRONGSEQUENCE, config)
    while sm.state is not SmState.INVALID:
        sm.check(ERROR, config)
    for _ in range(config.window_size):
        sm.check(ERROR, config)  # a window full of errors
    w = config.window_size
    # k OKs leave w - k errors: VALID once k >= MinOkStateInvalid and w - k <= MaxError...
    switch = max(config.min_ok_state_invalid, w - config.max_error_state_invalid)
    for k in range(1, switch + 1):
        state = sm.check(OK, config)
        assert state is (SmState.VALID if k == switch else SmState.INVALID), k


def _oracle(results: list[ProfileStatus], config: SmConfig) -> list[SmState]:
    """E2E_SMCheck with OkCount and ErrorCount counted over the whole window every time."""
    state, window, out = SmState.NODATA, [ProfileStatus.NOTAVAILABLE] * config.window_size, []
    top = 0
    for r in results:
        if state is SmState.NODATA:
            if r is not ERROR and r is not ProfileStatus.NONEWDATA:
                state = SmState.INIT
        else:
            window[top] = r
            top = (top + 1) % config.window_size
            ok, err = window.count(OK), window.count(ERROR)
            if state is SmState.INIT:
                if err <= config.max_error_state_init and ok >= config.min_ok_state_init:
                    state = SmState.VALID
                elif err > config.max_error_state_init:
                    state = SmState.INVALID
            elif state is SmState.VALID:
                if not (err <= config.max_error_state_valid and ok >= config.min_ok_state_valid):
                    state = SmState.INVALID
            elif err <= config.max_error_state_invalid and ok >= config.min_ok_state_invalid:
                state = SmState.VALID
        out.append(state)
    return out


@pytest.mark.parametrize("config", CONFIGS, ids=str)
@given(results=st.lists(st.sampled_from(list(ProfileStatus)), max_size=60))
def test_the_incremental_counts_give_the_states_of_a_full_recount(
    config: SmConfig, results: list[ProfileStatus]
) -> None:
    sm = SmCheckState(config)
    assert [sm.check(r, config) for r in results] == _oracle(results, config)
    assert sm.ok_count == sm.window.count(OK)
    assert sm.error_count == sm.window.count(ERROR)


def test_the_profile_2_results_map_as_r4_2_specifies() -> None:
    assert {s for s, p in PROFILE_STATUS.items() if p is OK} == {
        P02Status.OK,
        P02Status.OKSOMELOST,
        P02Status.SYNC,
    }
    assert PROFILE_STATUS[P02Status.INITIAL] is ProfileStatus.WRONGSEQUENCE
    assert PROFILE_STATUS[P02Status.WRONGCRC] is ERROR
    assert set(PROFILE_STATUS) == set(P02Status)


def test_state_machine_configuration_ranges() -> None:
    with pytest.raises(ValueError, match=r"window_size must be 1\.\.64"):
        SmConfig(window_size=0)
    with pytest.raises(ValueError, match=r"min_ok_state_valid must be 0\.\.window_size"):
        SmConfig(window_size=3, min_ok_state_valid=4)


# -- configuration from the DBC -------------------------------------------------------------
def test_the_packaged_dbc_declares_the_documented_defaults(codec: Codec) -> None:
    for spec in codec.network.messages:
        if spec.name.startswith("DIAG_"):  # ISO-TP frames: no E2E (tests/dbc/test_network.py)
            continue
        assert spec.e2e is not None and spec.e2e_sm == SmConfig()
        assert spec.e2e.max_delta_counter_init == 2
        assert spec.e2e.max_no_new_or_repeated_data == 2
        assert spec.e2e.sync_counter_init == 2
    dbc = codec.network.database.dbc
    assert dbc is not None
    assert dbc.attribute_definitions["E2E_SM_WindowSize"].default_value == 3


def test_message_attributes_configure_the_check_and_the_state_machine(tmp_path: Path) -> None:
    codec = _codec(tmp_path, E2E_SyncCounterInit=5, E2E_SM_WindowSize=6, E2E_SM_MinOkStateInvalid=4)
    sas = codec.network.message(SAS)
    assert sas.e2e is not None and sas.e2e.sync_counter_init == 5
    assert sas.e2e.max_delta_counter_init == 2  # not set: the DBC's default
    assert sas.e2e_sm == SmConfig(window_size=6, min_ok_state_invalid=4)
    assert codec.network.message("IMU_YawRateAccel").e2e_sm == SmConfig()
    rx = codec.receiver()
    assert rx[SAS].sm is not None and len(rx[SAS].sm.window) == 6


@pytest.mark.parametrize(
    ("attributes", "message"),
    [
        ({"E2E_SM_MinOkStateValid": 4}, "E2E_SM_MinOkStateValid: min_ok_state_valid must be"),
        ({"E2E_MaxNoNewOrRepeatedData": 15}, "E2E_MaxNoNewOrRepeatedData: max_no_new_or"),
    ],
)
def test_a_bad_attribute_is_refused_by_name(
    tmp_path: Path, attributes: dict[str, int], message: str
) -> None:
    with pytest.raises(NetworkDefinitionError, match=f"{SAS}: attribute {message}"):
        _codec(tmp_path, **attributes)


def test_a_dbc_without_the_attribute_definitions_gets_the_class_defaults(
    tmp_path: Path,
) -> None:
    text = "".join(
        line + "\n"
        for line in DBC_PATH.read_text().splitlines()
        if not any(f'"{p}' in line for p in ("E2E_SM_", "E2E_Max", "E2E_Sync"))
    )
    path = tmp_path / "plain.dbc"
    path.write_text(text)
    spec = Codec(path).network.message(SAS)
    assert spec.e2e == Profile2(spec.e2e.data_ids if spec.e2e else ())
    assert spec.e2e_sm == SmConfig()


# -- the receiver -----------------------------------------------------------------------------
@pytest.mark.parametrize("sync", [1, 2, 4])
def test_a_spliced_frame_does_not_make_the_next_frames_usable_before_the_sync_count(
    tmp_path: Path, sync: int
) -> None:
    """A forged frame with a correct CRC and a counter 8 ahead, then the forger's own frames
    in sequence: none usable before SyncCounterInit SYNC frames; the genuine sender's next
    frames are not either (each resynchronises once more)."""
    codec = _codec(tmp_path, E2E_SyncCounterInit=sync)
    genuine, rx = codec.transmitter(), codec.receiver()
    now = itertools.count()
    for _ in range(5):
        rx.receive(_sas(genuine), next(now) * 0.01)
    assert rx[SAS].usable and rx[SAS].e2e_state is SmState.VALID
    forger = codec.transmitter()
    forger.set_next_counter(SAS, (genuine.last_counter(SAS) + 8) % 16)
    verdicts = [rx.receive(_sas(forger), next(now) * 0.01) for _ in range(sync + 2)]
    assert verdicts == [
        MessageStatus.WRONG_SEQUENCE,
        *[MessageStatus.SYNC] * sync,
        MessageStatus.OK,
    ]
    # and the genuine stream after one spliced frame
    genuine, rx = codec.transmitter(), codec.receiver()
    for _ in range(5):
        rx.receive(_sas(genuine), next(now) * 0.01)
    forger.set_next_counter(SAS, (genuine.last_counter(SAS) + 8) % 16)
    assert rx.receive(_sas(forger), next(now) * 0.01) is MessageStatus.WRONG_SEQUENCE
    usable = []
    for _ in range(sync + 3):
        rx.receive(_sas(genuine), next(now) * 0.01)
        usable.append(rx[SAS].usable)
    assert usable == [False] * (sync + 1) + [True, True]


def test_checks_without_new_data_come_from_update_once_per_cycle(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    rx.receive(_sas(tx), 1.000)
    rx.receive(_sas(tx), 1.010)
    no_new = rx[SAS].counts
    rx.update(1.010 + 0.0149)  # under 1.5 cycle times: a late frame is no NONEWDATA
    assert no_new[MessageStatus.NO_NEW_DATA] == 0
    rx.update(1.010 + 0.0151)
    assert no_new[MessageStatus.NO_NEW_DATA] == 1
    rx.update(1.010 + 0.0249)
    assert no_new[MessageStatus.NO_NEW_DATA] == 1
    rx.update(1.010 + 0.0351)  # two more cycle slots passed
    assert no_new[MessageStatus.NO_NEW_DATA] == 3
    assert rx[SAS].p02 is not None and rx[SAS].p02.no_new_or_repeated_data_counter == 3
    assert rx[SAS].status is MessageStatus.TIMEOUT  # 3 cycle times: the timeout too
    rx.update(1000.0)  # after a long pause: at most 16 checks in one call
    assert no_new[MessageStatus.NO_NEW_DATA] == 19
    # three checks without data exceed MaxNoNewOrRepeatedData (2): resynchronisation
    assert rx.receive(_sas(tx), 1000.001) is MessageStatus.SYNC


def test_the_window_of_no_new_data_makes_a_silent_message_invalid(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    for k in range(4):
        rx.receive(_sas(tx), k * 0.01)
    rx.update(0.03 + 0.0151)
    rx.update(0.03 + 0.0251)
    assert rx[SAS].e2e_state is SmState.VALID  # one OK left in the window of 3
    rx.update(0.03 + 0.0351)
    assert rx[SAS].e2e_state is SmState.INVALID
    summary = rx.summary()["messages"][SAS]  # type: ignore[index]
    assert summary["e2e_state"] == "invalid" and summary["no new data"] == 3
    assert summary["e2e_invalid_entries"] == 1
    # INVALID -> VALID needs 2 OK and no error in the window (SYNC frames count as OK)
    statuses, usable = [], []
    for k in range(5):
        statuses.append(rx.receive(_sas(tx), 0.1 + k * 0.01))
        usable.append(rx[SAS].usable)
    assert statuses[:3] == [MessageStatus.SYNC] * 3
    assert usable == [False, False, False, True, True]


def test_two_crc_errors_in_the_window_make_the_message_invalid(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    for k in range(3):
        rx.receive(_sas(tx), k * 0.01)
    rx.receive(with_crc_corrupted(_sas(tx)), 0.03)
    assert rx[SAS].e2e_state is SmState.VALID  # MaxErrorStateValid 1
    rx.receive(with_crc_corrupted(_sas(tx)), 0.04)
    assert rx[SAS].e2e_state is SmState.INVALID
    rx.receive(_sas(tx), 0.05)  # delta 3: OKSOMELOST, but one error still in the window
    assert rx[SAS].status is MessageStatus.LOST_FRAMES and not rx[SAS].usable


@pytest.mark.parametrize(
    "name", [spec.name for spec in Codec().network.messages if spec.e2e is not None]
)
def test_every_single_bit_flip_at_every_counter_value_is_detected(codec: Codec, name: str) -> None:
    """The data IDs of a message must not let a flipped counter bit keep the CRC (a linear
    CRC: whether a flip is caught depends on the counter, not on the payload)."""
    spec = codec.network.message(name)
    tx = codec.transmitter()
    for _ in range(16):
        good = tx.encode_raw(name, {})
        for bit in range(8, 8 * spec.length):
            rx = codec.receiver()
            verdict = rx.receive(with_bit_flipped(good, bit), 0.0)
            assert verdict is MessageStatus.WRONG_CRC, (tx.last_counter(name), bit)
