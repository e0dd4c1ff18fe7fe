"""Hostile pipeline files (issue 8, config security), shared by the tests and the benchmark
``benchmarks/bench_config.py``. Each is the text of a file the loader must reject quickly."""

from __future__ import annotations

SENTINEL_NAME = "payload_ran"


def alias_bomb(levels: int = 10, fan: int = 9) -> str:
    """Billion laughs: ``fan`` strings, then ``levels - 1`` lists of ``fan`` aliases each to
    the previous one (9**10 values once expanded)."""
    names = [f"l{i}" for i in range(levels)]
    lines = [f"{names[0]}: &{names[0]} [" + ", ".join(['"lol"'] * fan) + "]"]
    for prev, cur in zip(names, names[1:], strict=False):
        lines.append(f"{cur}: &{cur} [" + ", ".join([f"*{prev}"] * fan) + "]")
    return "\n".join(lines) + "\n"


def oversize(megabytes: float = 10.0) -> str:
    """A syntactically valid mapping of ``megabytes`` MB (one short key per line)."""
    line = "k{:07d}: 1234567890\n"
    n = int(megabytes * 1_000_000 / len(line.format(0)))
    return "name: big\n" + "".join(line.format(i) for i in range(n))


def deep(levels: int = 10_000) -> str:
    """``levels`` nested flow sequences."""
    return "deep: " + "[" * levels + "]" * levels + "\n"


def python_payload(sentinel: str) -> str:
    """A ``!!python/object/apply`` value that, if constructed, would create ``sentinel``."""
    return (
        "name: evil\n"
        f"world: !!python/object/apply:os.system [\"touch '{sentinel}'\"]\n"
        f"x: !!python/object/apply:pathlib.Path.touch [!!python/object/apply:pathlib.Path "
        f"['{sentinel}']]\n"
    )
