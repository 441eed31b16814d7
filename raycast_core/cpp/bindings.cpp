// Placeholder module definition; the C++ core fills this in.
#include <nanobind/nanobind.h>
namespace nb = nanobind;
NB_MODULE(_core, m) { m.def("version", []() { return "0.1.0"; }); }
