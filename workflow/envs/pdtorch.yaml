# Software of every rule, for `snakemake --sdm conda` (not needed when pdtorch is
# installed in the environment Snakemake runs in, the usual local set-up): the pins of
# requirements.lock (pins.txt, written with it by scripts/lock.sh) as constraints.
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - --extra-index-url https://download.pytorch.org/whl/cpu
      - -c pins.txt
      - -e ../..
