"""``python -m prognosis``: the command line."""

from prognosis.cli import main

if __name__ == "__main__":
    main()
