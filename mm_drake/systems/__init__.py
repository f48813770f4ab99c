"""The blocks of the paper's Figure 9 as Drake ``LeafSystem`` s, one per module.

Each module's class docstring lists its ports (named after the paper's signals), its discrete
state groups and rates, its parameters and the law it computes, in SI units.
"""
