#include <pybind11/pybind11.h>
PYBIND11_MODULE(_hands, m) { m.doc() = "hands"; }
