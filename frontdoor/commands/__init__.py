"""One module per CLI command; each exposes ``register(subparsers)``.

``register`` adds the command's parser and sets ``func`` to a callable
``func(args) -> int`` (the exit code).
"""


def parse_band_hz(text: str, example: str) -> tuple[float, float]:
    """``--band-hz LOW,HIGH`` as two floats; an InputError naming the flag and ``example`` otherwise."""
    from ..io import InputError

    try:
        band = tuple(float(v) for v in text.split(","))
    except ValueError:
        band = ()
    if len(band) != 2:
        raise InputError(None, f"--band-hz {text!r} is not LOW,HIGH", f"give the band's edges in Hz, e.g. --band-hz {example}")
    return band
