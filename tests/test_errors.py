from __future__ import annotations

import pytest

from mssr.errors import (
    ConfigurationError,
    DeviceError,
    FrameError,
    MssrError,
    MssrTimeoutError,
)


@pytest.mark.parametrize(
    ("cls", "builtin"),
    [
        (MssrTimeoutError, TimeoutError),
        (FrameError, ValueError),
        (DeviceError, OSError),
        (ConfigurationError, ValueError),
    ],
)
def test_each_error_is_both_mssr_and_builtin(cls: type[MssrError], builtin: type) -> None:
    with pytest.raises(builtin) as info:
        raise cls("boom")
    assert isinstance(info.value, MssrError)
    assert str(info.value) == "boom"


def test_timeout_is_caught_by_plain_except_timeouterror() -> None:
    caught = None
    try:
        raise MssrTimeoutError("no answer")
    except TimeoutError as exc:
        caught = exc
    assert isinstance(caught, MssrTimeoutError)
