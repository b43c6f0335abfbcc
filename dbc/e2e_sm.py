"""The AUTOSAR E2E state machine (``E2E_SMCheck``): whether a message's data may be used.

AUTOSAR_SWS_E2ELibrary (R4.2 to R19-11, one ``WindowSize``), as Arctic Core's open
``E2E_SM.c`` implements it (read for this, not copied): the state machine keeps the last
``WindowSize`` profile results; ``OkCount`` and ``ErrorCount`` are how many of them are
``E2E_P_OK`` and ``E2E_P_ERROR`` (REPEATED, WRONGSEQUENCE and NONEWDATA count as neither).

* NODATA: a result other than ERROR or NONEWDATA goes to INIT (without entering the window).
* INIT: VALID when ``ErrorCount <= MaxErrorStateInit`` and ``OkCount >= MinOkStateInit``;
  INVALID when ``ErrorCount > MaxErrorStateInit``; else INIT.
* VALID: stays while ``ErrorCount <= MaxErrorStateValid`` and ``OkCount >= MinOkStateValid``;
  else INVALID.
* INVALID: VALID when ``ErrorCount <= MaxErrorStateInvalid`` and
  ``OkCount >= MinOkStateInvalid``; else INVALID.
* DEINIT: before ``E2E_SMCheckInit``; a :class:`SmCheckState` is initialised when created
  (and by :meth:`SmCheckState.init`), so the receiver never checks in DEINIT.

Profile 2 results map to the profile-independent ones as ``E2E_P02MapStatusToSM`` with the
R4.2 profile behaviour: OK, OKSOMELOST and SYNC are E2E_P_OK; INITIAL and WRONGSEQUENCE are
E2E_P_WRONGSEQUENCE; WRONGCRC (and a frame of the wrong length, a check input error) is
E2E_P_ERROR; REPEATED and NONEWDATA keep their names.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from espsim.dbc.e2e import P02Status

MAX_WINDOW_SIZE = 64
"""Largest window accepted (AUTOSAR's is a uint8; real configurations use a few results)."""


class ProfileStatus(enum.Enum):
    """``E2E_PCheckStatusType``: a profile's result, profile-independent."""

    OK = "E2E_P_OK"
    REPEATED = "E2E_P_REPEATED"
    WRONGSEQUENCE = "E2E_P_WRONGSEQUENCE"
    ERROR = "E2E_P_ERROR"
    NOTAVAILABLE = "E2E_P_NOTAVAILABLE"
    NONEWDATA = "E2E_P_NONEWDATA"

    __hash__ = object.__hash__  # members are singletons; Enum's own hash is Python code


class SmState(enum.Enum):
    """``E2E_SMStateType``."""

    VALID = "valid"
    DEINIT = "deinit"
    NODATA = "nodata"
    INIT = "init"
    INVALID = "invalid"

    __hash__ = object.__hash__


PROFILE_STATUS: dict[P02Status, ProfileStatus] = {
    P02Status.OK: ProfileStatus.OK,
    P02Status.OKSOMELOST: ProfileStatus.OK,
    P02Status.SYNC: ProfileStatus.OK,
    P02Status.INITIAL: ProfileStatus.WRONGSEQUENCE,
    P02Status.WRONGSEQUENCE: ProfileStatus.WRONGSEQUENCE,
    P02Status.WRONGCRC: ProfileStatus.ERROR,
    P02Status.REPEATED: ProfileStatus.REPEATED,
    P02Status.NONEWDATA: ProfileStatus.NONEWDATA,
}
"""``E2E_P02MapStatusToSM`` (R4.2 profile behaviour) for a check that returned E2E_E_OK."""


@dataclass(frozen=True, slots=True)
class SmConfig:
    """``E2E_SMConfigType``: the window and the thresholds of each state (counts of results).

    Defaults (also the DBC's attribute defaults): a window of 3; INIT becomes VALID on the
    first OK with at most one error; VALID stays while one of the last 3 is OK and at most
    one is an error; INVALID becomes VALID with 2 OK and no error among the last 3.
    """

    window_size: int = 3
    min_ok_state_init: int = 1
    max_error_state_init: int = 1
    min_ok_state_valid: int = 1
    max_error_state_valid: int = 1
    min_ok_state_invalid: int = 2
    max_error_state_invalid: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.window_size <= MAX_WINDOW_SIZE:
            raise ValueError(f"window_size must be 1..{MAX_WINDOW_SIZE}, got {self.window_size}")
        for name in (
            "min_ok_state_init",
            "max_error_state_init",
            "min_ok_state_valid",
            "max_error_state_valid",
            "min_ok_state_invalid",
            "max_error_state_invalid",
        ):
            value = getattr(self, name)
            if not 0 <= value <= self.window_size:
                raise ValueError(f"{name} must be 0..window_size ({self.window_size}), got {value}")


class SmCheckState:
    """``E2E_SMCheckStateType`` of one message at one receiver; :meth:`check` is
    ``E2E_SMCheck``."""

    __slots__ = ("error_count", "ok_count", "state", "top", "window")

    def __init__(self, config: SmConfig) -> None:
        self.window: list[ProfileStatus] = []
        self.top = 0
        self.ok_count = 0
        self.error_count = 0
        self.state = SmState.DEINIT
        self.init(config)

    def init(self, config: SmConfig) -> None:
        """``E2E_SMCheckInit``: an empty window (NOTAVAILABLE) and state NODATA."""
        self.window = [ProfileStatus.NOTAVAILABLE] * config.window_size
        self.top = 0
        self.ok_count = 0
        self.error_count = 0
        self.state = SmState.NODATA

    def check(self, status: ProfileStatus, config: SmConfig) -> SmState:
        """Add one profile result and return the new state."""
        state = self.state
        if state is SmState.NODATA:
            if status is not ProfileStatus.ERROR and status is not ProfileStatus.NONEWDATA:
                self.state = SmState.INIT
            return self.state
        if state is SmState.DEINIT:
            return state
        # E2E_SMAddStatus: the result replaces the oldest one; the counts follow (kept
        # incrementally: the same numbers as counting the whole window)
        window, top = self.window, self.top
        old = window[top]
        if old is ProfileStatus.OK:
            self.ok_count -= 1
        elif old is ProfileStatus.ERROR:
            self.error_count -= 1
        window[top] = status
        if status is ProfileStatus.OK:
            self.ok_count += 1
        elif status is ProfileStatus.ERROR:
            self.error_count += 1
        top += 1
        self.top = 0 if top == len(window) else top
        ok, errors = self.ok_count, self.error_count
        if state is SmState.VALID:
            if errors > config.max_error_state_valid or ok < config.min_ok_state_valid:
                self.state = SmState.INVALID
        elif state is SmState.INIT:
            if errors <= config.max_error_state_init and ok >= config.min_ok_state_init:
                self.state = SmState.VALID
            elif errors > config.max_error_state_init:
                self.state = SmState.INVALID
        elif errors <= config.max_error_state_invalid and ok >= config.min_ok_state_invalid:
            self.state = SmState.VALID
        return self.state
