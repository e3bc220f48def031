"""The paper's own numbers, typed from its appendix tables (procgen.json); read by gendgrl.report.paper."""
