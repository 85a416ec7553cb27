#pragma once
// cutrace.Structure: a built or loaded acceleration structure in Python (builders/structure_file.h)
// — saved and loaded as files, traced on a chosen device ("cpu", "cuda:N"), and handed to
// cutrace.render so a sequence of frames builds once.
#include <nanobind/nanobind.h>

#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "cutrace/builders/builder.h"
#include "cutrace/trace/tracer.h"

namespace cutrace::py {

namespace nb = nanobind;

/// The Python object: the structure (shared with the renders that use it) and, per device and
/// thread count, a Tracer over it made on first use.
struct PyStructure {
  std::shared_ptr<const BuiltAccel> built;
  BvhBuilder builder = BvhBuilder::Sah;
  std::map<std::pair<std::string, unsigned>, std::unique_ptr<Tracer>> tracers;
  std::mutex tracers_mutex;
};

/// "cpu", "cpu:0", "cuda", "cuda:N", "auto" (cuda:0 when usable, else cpu), Open3D's "CPU:0" /
/// "CUDA:1": the kind and index, checked against the machine (ValueError for a malformed name,
/// RuntimeError for a device that does not exist).
DeviceKind parse_device_index(const std::string& device, int* index);

/// Adds cutrace.Structure to the module (after Scene is bound).
void register_structures(nb::module_& m);

}  // namespace cutrace::py
