"""Preview or build the documentation site (MkDocs Material, the `docs` extra).

    python -m sensorless.docs              # mkdocs serve: http://127.0.0.1:8000, live reload
    python -m sensorless.docs build        # mkdocs build --strict into ./site

Run it in the repository (the site's sources are its docs/ folder and mkdocs.yml); any
further arguments go to mkdocs as they are.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def config_file() -> Path | None:
    """The repository's mkdocs.yml: in the working folder, else beside the source tree."""
    for folder in (Path.cwd(), Path(__file__).resolve().parents[2]):
        if (folder / "mkdocs.yml").is_file():
            return folder / "mkdocs.yml"
    return None


def main(argv=None) -> int:
    """Run `mkdocs serve` (default) or `mkdocs build --strict` on the repository's site.

    Parameters
    ----------
    argv : list of str, optional
        ``["build", ...]`` or ``["serve", ...]`` followed by mkdocs options; default
        ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status: mkdocs's, or 2 if there is no mkdocs.yml or mkdocs is missing.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    command = args.pop(0) if args and args[0] in ("serve", "build") else "serve"
    config = config_file()
    if config is None:
        print("sensorless: error: no mkdocs.yml here; run this in the sensorless repository",
              file=sys.stderr)
        return 2
    try:
        import mkdocs  # noqa: F401
    except ImportError:
        print("sensorless: error: the docs need MkDocs: pip install 'sensorless[docs]'",
              file=sys.stderr)
        return 2
    strict = ["--strict"] if command == "build" and "--strict" not in args else []
    return subprocess.call([sys.executable, "-m", "mkdocs", command, "-f", str(config),
                            *strict, *args])


if __name__ == "__main__":
    sys.exit(main())
