"""UTC epochs to the TT Julian dates the ephemerides need."""

from __future__ import annotations

from datetime import UTC, datetime

#: TT - UTC [s]: TAI - UTC = 37 s since 2017-01-01 (IERS Bulletin C) plus TT - TAI = 32.184 s.
#: No leap second has been announced since; the ephemeris error (0.1 deg) dwarfs any change.
TT_MINUS_UTC_S = 69.184
#: Julian date of the Unix epoch 1970-01-01T00:00:00 [d].
JD_UNIX_EPOCH = 2440587.5


def jd_utc(epoch: datetime) -> float:
    """Julian date (UTC) of a timezone-aware datetime."""
    if epoch.tzinfo is None:
        raise ValueError("epoch must be timezone-aware (UTC)")
    return JD_UNIX_EPOCH + epoch.astimezone(UTC).timestamp() / 86400.0


def jd_tt(epoch: datetime) -> float:
    """Julian date in Terrestrial Time of a UTC epoch."""
    return jd_utc(epoch) + TT_MINUS_UTC_S / 86400.0


#: Epochs accepted: the low-precision Sun/Moon series (Montenbruck & Gill §3.3.2) are fitted
#: around J2000 and validated against DE421, which covers 1900-2050.
EPOCH_MIN = datetime(1950, 1, 1, tzinfo=UTC)
EPOCH_MAX = datetime(2100, 1, 1, tzinfo=UTC)


def parse_utc(text: str) -> datetime:
    """ISO 8601 with Z or an offset, e.g. 2027-03-01T00:00:00Z, between 1950 and 2100.

    Raises ValueError whose message ("must be ...") states the accepted form and range.
    """
    try:
        epoch = datetime.fromisoformat(text.replace("Z", "+00:00"))
        if epoch.tzinfo is None:
            raise ValueError(f"must carry a UTC offset or Z (got {text!r})")
        epoch = epoch.astimezone(UTC)
    except (ValueError, OverflowError) as err:
        raise ValueError(f"must be ISO 8601 UTC like 2027-03-01T00:00:00Z "
                         f"(got {text!r}: {err})") from err
    if not EPOCH_MIN <= epoch < EPOCH_MAX:
        raise ValueError(f"must be in [1950-01-01, 2100-01-01) UTC, the validity of the "
                         f"Sun/Moon series (got {text!r})")
    return epoch
