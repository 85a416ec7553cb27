#pragma once
// Arrays between Python and the queries: borrowing inputs from any DLPack producer (NumPy, PyTorch,
// CuPy, JAX, …) or __cuda_array_interface__ object without copying or converting them, checking
// dtype, shape and device with errors that say what was expected; and result blocks handed to
// Python as NumPy arrays (host) or DLPack CUDA arrays (device) that own their memory.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <optional>
#include <string>
#include <vector>

#include "queries.h"

namespace cutrace::py {

namespace nb = nanobind;

/// An array borrowed from Python: its memory, not a copy. Strides are in elements.
struct ArrayRef {
  const void* data = nullptr;
  uint8_t code = 0, bits = 0;  ///< DLPack dtype (nb::dlpack::dtype_code, bits)
  std::vector<int64_t> shape, strides;
  bool on_device = false;      ///< CUDA (or CUDA-managed) memory
  int device_id = 0;
  std::optional<nb::ndarray<nb::ro>> keep;  ///< the DLPack import (read-only: cutrace never writes inputs)

  size_t size() const;
  std::string shape_str() const;
  std::string dtype_str() const;
  std::string device_str() const;
  bool is_float32() const { return code == uint8_t(nb::dlpack::dtype_code::Float) && bits == 32; }
  bool is_integer() const {
    return code == uint8_t(nb::dlpack::dtype_code::Int) || code == uint8_t(nb::dlpack::dtype_code::UInt);
  }
};

/// Borrows `obj` (DLPack, buffer protocol, or __cuda_array_interface__), read-only: memory-mapped
/// .npy files, np.broadcast_to views and arrays with flags.writeable=False are valid inputs.
/// TypeError when it is not an array or its producer refuses to export it (e.g. a tensor that
/// requires grad: the producer's reason, as a TypeError; never a BufferError).
ArrayRef borrow_array(nb::handle obj, const char* what);

/// Checks float32, shape (..., width) and the memory of `a` for a scene on `device` and returns
/// the rays' view (leading dimensions flattened). TypeError / ValueError name what was expected.
RaysView rays_view(const ArrayRef& a, const char* what, int64_t width, DeviceKind device);

/// Elements of an array (any layout, host or device memory) in C order, on the host, as float.
/// TypeError unless float32.
std::vector<float> float32_elements(const ArrayRef& a, const char* what);
/// Elements of an integer array of any width and sign, as int64 (values above INT64_MAX clamp).
std::vector<int64_t> integer_elements(const ArrayRef& a, const char* what);
/// ValueError unless a has `ndim` dimensions with the last equal to `last` (when last > 0).
void require_shape(const ArrayRef& a, const char* what, size_t ndim, int64_t last, const char* expected);

/// One result block (host or device memory) until Python owns it.
class ResultBlock {
 public:
  ResultBlock() = default;
  ResultBlock(size_t bytes, bool on_device);
  ~ResultBlock();
  ResultBlock(ResultBlock&& o) noexcept;
  ResultBlock& operator=(ResultBlock&& o) noexcept;
  ResultBlock(const ResultBlock&) = delete;
  ResultBlock& operator=(const ResultBlock&) = delete;

  uint8_t* data() const { return data_; }
  bool on_device() const { return on_device_; }
  /// Hands the memory to a capsule that frees it when the last array viewing it is gone.
  nb::capsule release_to_capsule();

 private:
  uint8_t* data_ = nullptr;
  bool on_device_ = false;
};

/// The Python array library an input came from; device results are returned in it.
enum class Framework { Other, PyTorch, CuPy, Jax };
Framework framework_of(nb::handle obj);

/// The arrays of `fields` in a block: field k has shape lead + (inner,) when inner > 1. Host blocks
/// become NumPy arrays; device blocks arrays of `fw` on cuda:0 (PyTorch tensors, CuPy or JAX arrays,
/// else DLPack objects, nanobind.nb_ndarray), all views of the block, which they keep alive.
std::vector<nb::object> result_arrays(ResultBlock& block, const Field* fields, size_t num_fields,
                                      const std::vector<size_t>& lead, size_t records, Framework fw);
template <size_t K>
std::vector<nb::object> result_arrays(ResultBlock& block, const Field (&fields)[K], const std::vector<size_t>& lead,
                                      size_t records, Framework fw) {
  return result_arrays(block, fields, K, lead, records, fw);
}

/// Runs f; a cutrace::Error becomes a ValueError with its message (OutOfMemoryError passes on,
/// for the MemoryError translation).
template <class F>
auto value_errors(F f) -> decltype(f()) {
  try {
    return f();
  } catch (const OutOfMemoryError&) {
    throw;
  } catch (const Error& e) {
    throw nb::value_error(e.what());
  }
}

}  // namespace cutrace::py
