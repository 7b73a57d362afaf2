"""kneedesign: co-design workbench for knee wheels on ANYmal C (Valsecchi et al., steep planetary terrain)."""

__version__ = "0.1.0"
MODEL_VERSION = "3"  # 3: stock KFE-to-foot vector (shin pitch), FOOT inertials; 2: faceted rim, hex hub bore
