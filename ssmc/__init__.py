"""ssmc: safe sliding mode control, after Gomez, Cruz-Ancona and Fridman.

Data flows one way::

    symbolic problem -> compiled problem -> closed loop -> trajectory -> metrics / figures

The symbolic core (:mod:`ssmc.systems`, :mod:`ssmc.energy`, :mod:`ssmc.manifold`) holds every
expression once, in sympy.  :mod:`ssmc.codegen` turns those expressions into numeric code,
:mod:`ssmc.simulate` integrates the closed loop and :mod:`ssmc.metrics` judges it.
"""
__version__ = "0.1.0"

