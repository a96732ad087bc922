# For `snakemake --sdm conda`: the same packages as pyproject.toml, plus hjcp itself.
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - torch==2.13.0
      - -e ../..
