"""``python -m mjcorridor``: the ``mjcorridor`` command (mjcorridor.commands)."""

from mjcorridor.commands import main

if __name__ == "__main__":
    main()
