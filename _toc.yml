# Table of contents (sphinx-external-toc format), in two numbered parts.
# Chapters live in book/; add a chapter to the part it belongs to (paths without extension).
# Chapter numbers run on across the parts (use_multitoc_numbering in _config.yml).
format: jb-book
root: book/intro
parts:
  - caption: The paper
    numbered: true
    chapters:
      - file: book/01_introduction
      - file: book/02_problem
      - file: book/03_energy
      - file: book/04_manifold
      - file: book/05_robust
      - file: book/06_example2
      - file: book/07_example3
      - file: book/08_errata
  - caption: Beyond the paper
    numbered: true
    chapters:
      - file: book/09_maps
      - file: book/10_robustness
      - file: book/11_own_system
      - file: book/12_filters
      - file: book/13_certified
  - caption: About this book
    chapters:
      - file: book/status
      - file: book/references
