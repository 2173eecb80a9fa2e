"""Equation (5): the lateral stiffness K_Ay of the fork from its geometry.

    1 / K_Ay = 1 / K_A,P1 + 1 / K_P1,P3                                     (5)

A lateral force F at the wheel end of the fork (P3) twists the horizontal arm A-P1 (length
= eccentric length e, lever = fork height H) and bends the vertical leg(s) P1-P3 (length H,
clamped at P1). Textbook formulas (e.g. Roark's Formulas for Stress and Strain):

    K_A,P1  = G J / (e H^2)            torsion of the arm, J of a rectangle b x t (b >= t):
                                       J = b t^3 (1/3 - 0.21 (t/b) (1 - t^4 / (12 b^4)))
    K_P1,P3 = n 3 E I / H^3            cantilever bending of n legs, I = b t^3 / 12

The default section (steel, two legs 25 x 4 mm, arm 30 x 4 mm) gives 33.1 kN/m at H =
150 mm and e = 20 mm, close to the 32.4 kN/m the paper measured (Table III) and, as the
paper remarks, a little stiffer than the real fork.
"""

from __future__ import annotations

from dataclasses import dataclass

from .params import ParameterError, ParamSpec

FORK_SPECS = {
    'height': ParamSpec('m', 'fork height H from the arm to the wheel axle (test caster: '
                        '0.13 to 0.16 m)', 0.01, 1.0, '(5)', True),
    'eccentric_length': ParamSpec('m', 'arm length, the eccentric length e', 0.0, 0.5, '(5)',
                                  True),
    'leg_width': ParamSpec('m', 'width of a leg along the running direction', 0.0, 0.2,
                           low_open=True),
    'leg_thickness': ParamSpec('m', 'thickness of a leg across (lateral bending)', 0.0, 0.05,
                               low_open=True),
    'arm_width': ParamSpec('m', "larger side of the arm's rectangular section", 0.0, 0.2,
                           low_open=True),
    'arm_thickness': ParamSpec('m', "smaller side of the arm's section", 0.0, 0.05,
                               low_open=True),
    'n_legs': ParamSpec('1', 'number of legs (1 or 2)', 1.0, 2.0),
    'E': ParamSpec('Pa', "Young's modulus", 1.0e8, 1.0e12, low_open=True),
    'G': ParamSpec('Pa', 'shear modulus', 1.0e7, 1.0e12, low_open=True),
}


@dataclass(frozen=True)
class ForkGeometry:
    """Geometry and material of the fork (SI units), validated on construction."""

    height: float = 0.150
    eccentric_length: float = 0.020
    leg_width: float = 0.025
    leg_thickness: float = 0.004
    arm_width: float = 0.030
    arm_thickness: float = 0.004
    n_legs: int = 2
    E: float = 206.0e9
    G: float = 79.3e9

    def __post_init__(self) -> None:
        for name, spec in FORK_SPECS.items():
            object.__setattr__(self, name, spec.check(name, getattr(self, name)))
        if self.n_legs not in (1.0, 2.0):
            raise ParameterError(f'n_legs={self.n_legs:g} must be 1 or 2')
        object.__setattr__(self, 'n_legs', int(self.n_legs))
        if self.arm_thickness > self.arm_width:
            raise ParameterError(f'arm_thickness={self.arm_thickness:g} m must not exceed '
                                 f'arm_width={self.arm_width:g} m')

    @property
    def K_A_P1(self) -> float:
        """Torsional stiffness of the arm seen at the wheel [N/m], eq. (5)."""
        b, t = self.arm_width, self.arm_thickness
        J = b * t ** 3 * (1.0 / 3.0 - 0.21 * (t / b) * (1.0 - t ** 4 / (12.0 * b ** 4)))
        return self.G * J / (self.eccentric_length * self.height ** 2)

    @property
    def K_P1_P3(self) -> float:
        """Bending stiffness of the leg(s) [N/m], eq. (5)."""
        I_leg = self.leg_width * self.leg_thickness ** 3 / 12.0   # second moment of area
        return self.n_legs * 3.0 * self.E * I_leg / self.height ** 3

    @property
    def K_Ay(self) -> float:
        """Equivalent lateral stiffness [N/m], eq. (5): the two in series."""
        return 1.0 / (1.0 / self.K_A_P1 + 1.0 / self.K_P1_P3)
