"""kneedesign: co-design workbench for knee wheels on ANYmal C (Valsecchi et al., steep planetary terrain)."""

__version__ = "0.1.0"
MODEL_VERSION = "1"
