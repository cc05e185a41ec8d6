"""pytest plugin (entry point `viewer_golden`): golden-image checks with `viewer compare`'s rule.

    def test_teapot(assert_matches_golden):
        assert_matches_golden(viewer.render("teapot.stl", samples=0), "teapot")

Goldens are `golden/NAME.png` beside the test file (or `--golden-dir`); `NAME_1.png`,
`NAME_2.png`, ... are alternate baselines (another driver's rendering), any of which may
match. `--update-goldens` writes NAME.png where it is missing or does not match. A failure
leaves NAME-actual.png, NAME-expected.png and NAME-diff.png in `--golden-artifacts`
(default test-artifacts/), the folder CI keeps.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    import numpy as np

    from viewer.checking.compare import CompareResult


def pytest_addoption(parser: pytest.Parser) -> None:
    g = parser.getgroup("viewer golden images")
    g.addoption(
        "--update-goldens",
        action="store_true",
        default=False,
        help="write golden images that are missing or do not match",
    )
    g.addoption(
        "--golden-dir",
        default=None,
        help="folder of golden images (default: golden/ beside each test file)",
    )
    g.addoption(
        "--golden-artifacts",
        default="test-artifacts",
        help="folder for failed actual/expected/diff images (default test-artifacts)",
    )


def baselines(folder: Path, name: str) -> list[Path]:
    """NAME.png, then NAME_1.png, NAME_2.png, ... as long as they exist."""
    found = []
    path, i = folder / f"{name}.png", 0
    while path.exists():
        found.append(path)
        i += 1
        path = folder / f"{name}_{i}.png"
    return found


class GoldenChecker:
    """The callable behind the fixture; keeps its folders so tests may inspect them."""

    def __init__(self, folder: Path, artifacts: Path, update: bool) -> None:
        self.folder, self.artifacts, self.update = folder, artifacts, update

    def _artifact(self, name: str, image: np.ndarray) -> Path:
        from viewer.surfaces.offscreen import write_png

        self.artifacts.mkdir(parents=True, exist_ok=True)
        return write_png(self.artifacts / name, image)

    def __call__(self, image: np.ndarray, name: str, **thresholds) -> CompareResult | None:
        """Pass if `image` matches any baseline of `name`; return the matching CompareResult."""
        import numpy as np

        from viewer.checking.compare import compare, write_diff
        from viewer.checking.images import load_image
        from viewer.errors import ViewerError
        from viewer.surfaces.offscreen import write_png

        image = np.ascontiguousarray(image)
        found = baselines(self.folder, name)
        if not found:
            if self.update:
                self.folder.mkdir(parents=True, exist_ok=True)
                write_png(self.folder / f"{name}.png", image)
                return None
            art = self._artifact(f"{name}-actual.png", image)
            pytest.fail(
                f"golden {self.folder / name}.png is missing (this render: {art}); "
                "run pytest --update-goldens to write it",
                pytrace=False,
            )
        # (baseline, its pixels, the comparison or None where sizes differ, why not)
        tried: list[tuple[Path, np.ndarray, CompareResult | None, str]] = []
        for path in found:
            try:
                ref = load_image(path)
            except ViewerError as e:  # a golden that is no usable PNG: one line, no traceback
                pytest.fail(f"golden {e}", pytrace=False)
            try:
                result = compare(ref, image, **thresholds)
            except ViewerError as e:  # a different size: no match, say why
                tried.append((path, ref, None, str(e)))
                continue
            if result.passed:
                return result
            tried.append((path, ref, result, result.reason))
        if self.update:
            write_png(found[0], image)
            return None
        # Report against the closest baseline (fewest failing interior pixels).
        scored = [
            (r.interior_failing + r.largest_blob, i)
            for i, (_, _, r, _) in enumerate(tried)
            if r is not None
        ]
        _, ref, closest, _ = tried[min(scored)[1]] if scored else tried[0]
        self._artifact(f"{name}-actual.png", image)
        self._artifact(f"{name}-expected.png", ref)
        if closest is not None:
            self.artifacts.mkdir(parents=True, exist_ok=True)
            write_diff(self.artifacts / f"{name}-diff.png", ref, image, closest)
        others = "".join(f"\n  {p.name}: {w}" for p, _, _, w in tried)
        pytest.fail(
            f"{name}: matches none of {len(found)} golden(s) in {self.folder}{others}\n"
            f"  images in {self.artifacts}/{name}-{{actual,expected,diff}}.png",
            pytrace=False,
        )


@pytest.fixture
def assert_matches_golden(request: pytest.FixtureRequest) -> GoldenChecker:
    """assert_matches_golden(image, name, **thresholds): compare with golden/NAME*.png."""
    config = request.config
    opt = config.getoption("golden_dir")
    folder = Path(opt) if opt else Path(str(request.path)).parent / "golden"
    artifacts = Path(config.getoption("golden_artifacts"))
    if not artifacts.is_absolute():
        artifacts = Path(str(config.rootpath)) / artifacts
    return GoldenChecker(folder, artifacts, bool(config.getoption("update_goldens")))
