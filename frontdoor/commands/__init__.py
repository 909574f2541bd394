"""One module per CLI command; each exposes ``register(subparsers)``.

``register`` adds the command's parser and sets ``func`` to a callable
``func(args) -> int`` (the exit code).
"""
