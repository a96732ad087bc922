"""What every job checks of the files it is given: that they are declared, and that per-alpha maps agree."""

from __future__ import annotations


def check_declared(paths, declared, job: str) -> None:
    """Refuse a planned file that is not among the files a job declares, so that no job reads or writes a file
    that the workflow does not track; ``declared`` None checks nothing (a job run by hand)."""
    if declared is None:
        return
    undeclared = sorted({str(p) for p in paths} - {str(p) for p in declared})
    if undeclared:
        raise ValueError(f"{job} plans files that are not among its declared inputs and outputs: {undeclared}")


def same_alphas(controller: str, **by_alpha) -> list[float]:
    """The alphas of mappings that must cover the same alphas, in the first one's order."""
    (first, firsts), *others = by_alpha.items()
    alphas = [float(a) for a in firsts]
    for name, mapping in others:
        if mapping is not None and sorted(float(a) for a in mapping) != sorted(alphas):
            raise ValueError(f"{controller}: {name} covers alphas {sorted(map(float, mapping))} but {first} "
                             f"covers {sorted(alphas)}")
    return alphas
