# @package population
# Every human of the run behaves as the `human` group says.
kind: cell
