"""The committed third-party-style test models (tests/models/*.xml) and how each was built.

Each entry is (design, options) for :func:`vendor_models.vendor_model`; the
files in tests/models/ are its output (test_external_models.py checks that
they still are, so the ground truth below is the truth of the files):

* ``a_connect``: balls at the platform made by ``connect`` closures, hinge-hinge
  cardans at the base;
* ``b_weld_offsets``: cardan chains with 2 mm hinge offsets, a three-hinge
  spherical joint, weld closures, a free platform, slides tilted 0.3°;
* ``c_leg1_tree``: the platform a child of leg 1 (ball joint), the other five
  legs closed by connects;
* ``d_mass_spread``: legs of different masses (±5 %), cardan masses from geoms
  (``inertiafromgeom``) beside explicit ``<inertial>`` elements;
* ``e_springs_2ms``: slide springs (500 N/m, rest 20 mm short of home), motors
  with gear 50, a 2 ms implicitfast step;
* ``f_heavy_large``: a platform three times the paper's mass on a layout 1.5
  times its size.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stewart import PlatformDesign, RigidBody, paper_design
from vendor_models import VendorOptions

MODELS_DIR = Path(__file__).parent / "models"


def large_design() -> PlatformDesign:
    """The paper's layout ×1.5 with a 9 kg platform (inertia ×3 × 1.5²)."""
    p = paper_design()
    return PlatformDesign.from_points(
        p.base_joints * 1.5, p.platform_joints * 1.5, stroke=(0.39, 0.72),
        platform=RigidBody(mass=9.0, com=np.zeros(3), inertia=p.platform.inertia * 6.75),
        home_pose=np.array([0.0, 0.0, 0.45, 0.0, 0.0, 0.0]), name="large")


CATALOGUE: dict[str, tuple[PlatformDesign, VendorOptions]] = {
    "a_connect": (paper_design(), VendorOptions(closure="connect")),
    "b_weld_offsets": (paper_design(), VendorOptions(platform_joint="3hinges", hinge_offset=0.002,
                                                     slide_tilt_deg=0.3)),
    "c_leg1_tree": (paper_design(), VendorOptions(closure="connect", topology="leg0")),
    "d_mass_spread": (paper_design(), VendorOptions(
        leg_mass_scale=(1.0, 1.05, 0.95, 1.0, 1.02, 0.98))),
    "e_springs_2ms": (paper_design(), VendorOptions(spring=(500.0, -0.02), actuator="motor",
                                                    gain=50.0, timestep=0.002)),
    "f_heavy_large": (large_design(), VendorOptions()),
}


def model_path(name: str) -> Path:
    return MODELS_DIR / f"{name}.xml"


if __name__ == "__main__":  # regenerate the files: python tests/vendor_catalogue.py
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from vendor_models import vendor_model

    MODELS_DIR.mkdir(exist_ok=True)
    for key, (design, options) in CATALOGUE.items():
        model_path(key).write_text(vendor_model(design, options)[0], encoding="utf-8")
        print(model_path(key))
