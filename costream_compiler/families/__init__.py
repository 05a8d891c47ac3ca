"""Procedurally generated task families (issue #29): family descriptions
(``families/*.yaml``, :mod:`.schema`), the generator that writes ordinary task + scene
folders from one and a seed (:mod:`.generate`), and ``costream eval --family``'s table broken
down by class (:mod:`.evaluate`)."""
