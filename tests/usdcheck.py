"""Pixar's own checks on a USD file: the compliance checker, or its successor.

``UsdUtils.ComplianceChecker`` (the rules ``usdchecker`` runs) is in usd-core
up to 25.x; from 26.x on those rules live in the validation framework
(``UsdValidation``: every registered validator, which is what ``usdchecker``
runs there).  :func:`check` runs whichever the installed usd-core has, once
per variant selection of the root prim's variant sets, and returns the errors
and warnings.
"""

from __future__ import annotations

import itertools
import os
import tempfile
from pathlib import Path


def _compliance_errors(path: Path) -> list[str]:
    from pxr import UsdUtils

    if hasattr(UsdUtils, "ComplianceChecker"):
        checker = UsdUtils.ComplianceChecker(arkit=False, skipARKitRootLayerCheck=False, rootPackageOnly=False,
                                             skipVariants=False, verbose=False)
        checker.CheckCompliance(str(path))
        return list(checker.GetErrors()) + list(checker.GetFailedChecks()) + list(checker.GetWarnings())
    from pxr import Usd, UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) >= 20, "the validation framework registered too few validators"
    stage = Usd.Stage.Open(str(path))
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    return [f"{e.GetName()}: {e.GetMessage()}" for e in errors
            if e.GetType() in (UsdValidation.ValidationErrorType.Error, UsdValidation.ValidationErrorType.Warn)]


def checker_name() -> str:
    from pxr import UsdUtils

    return "UsdUtils.ComplianceChecker" if hasattr(UsdUtils, "ComplianceChecker") else "UsdValidation"


def check(path: str | Path) -> dict[str, list[str]]:
    """Errors (and warnings) per variant selection: ``{"": [...]}`` without variant sets."""
    from pxr import Sdf, Usd

    path = Path(path)
    stage = Usd.Stage.Open(str(path))
    root = stage.GetDefaultPrim()
    sets = root.GetVariantSets()
    names = sets.GetNames()
    if not names:
        return {"": _compliance_errors(path)}
    out = {}
    choices = [sets.GetVariantSet(n).GetVariantNames() for n in names]
    for combo in itertools.product(*choices):
        # a layer beside the file (its relative asset paths, textures, resolve as the file's) that
        # references it with this selection
        layer = Sdf.Layer.FindOrOpen(str(path))
        fd, name = tempfile.mkstemp(prefix=f".{path.stem}-" + "-".join(combo) + "-", suffix=path.suffix,
                                    dir=path.parent)
        os.close(fd)
        copy = Path(name)
        try:
            layer.Export(str(copy))
            variant_stage = Usd.Stage.Open(str(copy))
            prim = variant_stage.GetDefaultPrim()
            for n, choice in zip(names, combo):
                prim.GetVariantSets().GetVariantSet(n).SetVariantSelection(choice)
            variant_stage.GetRootLayer().Save()
            out["/".join(combo)] = _compliance_errors(copy)
        finally:
            copy.unlink(missing_ok=True)
    return out
