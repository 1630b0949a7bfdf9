"""The add-on's operators, by feature: ``regions`` (tag, show colours), ``plan`` (plan, cancel,
evaluate, clear, select, defaults), ``render`` (render images, cancel), ``export`` (COLMAP, NeRF,
import plan), ``validate`` (validate the plan against rendered targets, cancel), ``view`` (apply a
fix, show a region, frame the plan); ``base`` holds the poll checks and the modal job base they
share. Operators that change data are undoable; every ``poll()`` says why an operator is
disabled."""
from . import export, plan, regions, render, shoot, validate, view

CLASSES = (regions.CLASSES + plan.CLASSES + render.CLASSES + export.CLASSES + validate.CLASSES
           + view.CLASSES + shoot.CLASSES)
