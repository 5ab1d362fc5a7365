"""SICK LMS 2xx (LMS 221) laser scanner: telegram codec, driver, and the pitching 3D scanner.

The codec does no I/O and is split along the protocol's seams:

* :mod:`.frame`: the command set, SICK's CRC, one telegram, the streaming
  :class:`TelegramDecoder`;
* :mod:`.requests`: host requests (modes, baud rates, variants, ...) and :func:`describe`;
* :mod:`.replies`: the configuration block, the typed replies and :func:`parse_reply`;
* :mod:`.scan`: units, measuring modes, 0xB0 measured values, scan layouts and the
  REP-103 :class:`~mssr.messages.LaserScan`.

Then :mod:`.driver` (:class:`Lms2xx`, a sensor of :class:`~mssr.messages.LaserScan`) and
:mod:`.pitching` (the 3D scanner built by pitching the 2D one: numba conversion kernels, a
sweep accumulator; :func:`write_ply` in :mod:`.cloud`). Every public name is importable
from this package.
"""

from mssr.drivers.sick_lms.cloud import write_ply
from mssr.drivers.sick_lms.driver import POWER_ON_BAUDRATE, Lms2xx, LmsStats
from mssr.drivers.sick_lms.frame import (
    ACK,
    MAX_LENGTH,
    NAK,
    REPLY_LENGTHS,
    REQUEST_LENGTHS,
    STX,
    Command,
    ReplyCode,
    Telegram,
    TelegramDecoder,
    TelegramStats,
    build_reply,
    build_telegram,
    check_byte,
    crc16,
    decode_telegram,
)
from mssr.drivers.sick_lms.pitching import (
    MountGeometry,
    PitchSource,
    SweepAccumulator,
    SweepProfile,
    pitching_to_points,
)
from mssr.drivers.sick_lms.replies import (
    CONFIG_LENGTH,
    STATUS_LENGTH,
    ConfigReply,
    GenericReply,
    LmsConfig,
    ModeReply,
    NotAcknowledged,
    Reply,
    StatusReply,
    TypeReply,
    VariantReply,
    expect_reply,
    parse_reply,
)
from mssr.drivers.sick_lms.requests import (
    BAUD_CODES,
    DEFAULT_PASSWORD,
    Mode,
    baud_request,
    check_variant,
    configure_request,
    describe,
    mode_request,
    read_config_request,
    scan_request,
    status_request,
    type_request,
    variant_request,
)
from mssr.drivers.sick_lms.scan import (
    MEASURING_MODES,
    MIRROR_HZ,
    MeasuredValues,
    MeasuringMode,
    Unit,
    decode_measured_values,
    encode_measured_values,
    measuring_mode,
    parse_measured_values,
    scan_layout,
    to_laser_scan,
)

__all__ = [
    "ACK",
    "BAUD_CODES",
    "CONFIG_LENGTH",
    "DEFAULT_PASSWORD",
    "MAX_LENGTH",
    "MEASURING_MODES",
    "MIRROR_HZ",
    "NAK",
    "POWER_ON_BAUDRATE",
    "REPLY_LENGTHS",
    "REQUEST_LENGTHS",
    "STATUS_LENGTH",
    "STX",
    "Command",
    "ConfigReply",
    "GenericReply",
    "Lms2xx",
    "LmsConfig",
    "LmsStats",
    "MeasuredValues",
    "MeasuringMode",
    "Mode",
    "ModeReply",
    "MountGeometry",
    "NotAcknowledged",
    "PitchSource",
    "Reply",
    "ReplyCode",
    "StatusReply",
    "SweepAccumulator",
    "SweepProfile",
    "Telegram",
    "TelegramDecoder",
    "TelegramStats",
    "TypeReply",
    "Unit",
    "VariantReply",
    "baud_request",
    "build_reply",
    "build_telegram",
    "check_byte",
    "check_variant",
    "configure_request",
    "crc16",
    "decode_measured_values",
    "decode_telegram",
    "describe",
    "encode_measured_values",
    "expect_reply",
    "measuring_mode",
    "mode_request",
    "parse_measured_values",
    "parse_reply",
    "pitching_to_points",
    "read_config_request",
    "scan_layout",
    "scan_request",
    "status_request",
    "to_laser_scan",
    "type_request",
    "variant_request",
    "write_ply",
]
