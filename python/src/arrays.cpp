// Borrowing Python arrays (DLPack / buffer protocol / __cuda_array_interface__) and handing results back.
#include "arrays.h"

#include <cstdlib>
#include <cstring>
#include <limits>

namespace cutrace::py {
namespace {

using nb::dlpack::dtype_code;

std::string join_shape(const std::vector<int64_t>& shape) {
  std::string s = "(";
  for (size_t k = 0; k < shape.size(); ++k) s += (k ? ", " : "") + std::to_string(shape[k]);
  return s + (shape.size() == 1 ? ",)" : ")");
}

/// C-order strides (elements) of `shape`.
std::vector<int64_t> contiguous_strides(const std::vector<int64_t>& shape) {
  std::vector<int64_t> st(shape.size());
  int64_t s = 1;
  for (size_t k = shape.size(); k-- > 0;) {
    st[k] = s;
    s *= shape[k];
  }
  return st;
}

/// An object that offers only __cuda_array_interface__ (v2/v3), e.g. Numba device arrays.
ArrayRef from_cuda_array_interface(nb::handle obj, const char* what) {
  const nb::dict cai = nb::cast<nb::dict>(obj.attr("__cuda_array_interface__"));
  ArrayRef a;
  for (nb::handle d : nb::cast<nb::tuple>(cai["shape"])) a.shape.push_back(nb::cast<int64_t>(d));
  const std::string ts = nb::cast<std::string>(cai["typestr"]);
  if (ts.size() < 3 || ts[0] == '>')
    throw nb::type_error((std::string(what) + ": unsupported __cuda_array_interface__ typestr '" + ts + "'").c_str());
  const char kind = ts[1];
  a.bits = uint8_t(8 * std::atoi(ts.c_str() + 2));
  a.code = kind == 'f' ? uint8_t(dtype_code::Float) : kind == 'i' ? uint8_t(dtype_code::Int)
         : kind == 'u' ? uint8_t(dtype_code::UInt) : kind == 'b' ? uint8_t(dtype_code::Bool) : uint8_t(255);
  if (a.code == 255)
    throw nb::type_error((std::string(what) + ": unsupported __cuda_array_interface__ typestr '" + ts + "'").c_str());
  a.data = reinterpret_cast<const void*>(nb::cast<uintptr_t>(nb::cast<nb::tuple>(cai["data"])[0]));
  if (cai.contains("mask") && !cai["mask"].is_none())
    throw nb::value_error((std::string(what) + ": masked __cuda_array_interface__ arrays are not supported").c_str());
  const size_t itemsize = a.bits / 8;
  if (cai.contains("strides") && !cai["strides"].is_none()) {
    for (nb::handle st : nb::cast<nb::tuple>(cai["strides"])) {
      const int64_t b = nb::cast<int64_t>(st);
      if (b % int64_t(itemsize))
        throw nb::value_error((std::string(what) + ": strides that are not a multiple of the item size").c_str());
      a.strides.push_back(b / int64_t(itemsize));
    }
  } else {
    a.strides = contiguous_strides(a.shape);
  }
  a.on_device = true;
  a.device_id = 0;  // the interface carries no device; the pointer's device is the current one
  return a;
}

/// Calls fn(k, element address) for every element in C order (host memory).
template <class Fn>
void for_each_element(const ArrayRef& a, const uint8_t* base, Fn fn) {
  const size_t itemsize = a.bits / 8, n = a.size(), nd = a.shape.size();
  std::vector<int64_t> idx(nd, 0);
  for (size_t k = 0; k < n; ++k) {
    int64_t off = 0;
    for (size_t d = 0; d < nd; ++d) off += idx[d] * a.strides[d];
    fn(k, base + off * int64_t(itemsize));
    for (size_t d = nd; d-- > 0;) {
      if (++idx[d] < a.shape[d]) break;
      idx[d] = 0;
    }
  }
}

/// Host memory of `a`: the array itself, or a host copy of the device span it covers (`staging`).
const uint8_t* host_base(const ArrayRef& a, std::vector<uint8_t>& staging) {
  if (!a.on_device || a.size() == 0) return static_cast<const uint8_t*>(a.data);
  int64_t lo = 0, hi = 0;
  for (size_t d = 0; d < a.shape.size(); ++d) (a.strides[d] < 0 ? lo : hi) += (a.shape[d] - 1) * a.strides[d];
  const size_t itemsize = a.bits / 8, bytes = size_t(hi - lo + 1) * itemsize;
  staging.resize(bytes);
  copy_device_to_host(staging.data(), static_cast<const uint8_t*>(a.data) + lo * int64_t(itemsize), bytes);
  return staging.data() - lo * int64_t(itemsize);
}

}  // namespace

size_t ArrayRef::size() const {
  size_t n = 1;
  for (int64_t d : shape) n *= size_t(d);
  return n;
}
std::string ArrayRef::shape_str() const { return join_shape(shape); }
std::string ArrayRef::dtype_str() const {
  switch (dtype_code(code)) {
    case dtype_code::Float: return "float" + std::to_string(bits);
    case dtype_code::Int: return "int" + std::to_string(bits);
    case dtype_code::UInt: return "uint" + std::to_string(bits);
    case dtype_code::Bool: return "bool";
    case dtype_code::Bfloat: return "bfloat" + std::to_string(bits);
    case dtype_code::Complex: return "complex" + std::to_string(bits);
    default: return "an unsupported dtype (DLPack code " + std::to_string(code) + ")";
  }
}
std::string ArrayRef::device_str() const { return on_device ? "cuda:" + std::to_string(device_id) : "cpu"; }

ArrayRef borrow_array(nb::handle obj, const char* what) {
  const bool has_dlpack = nb::hasattr(obj, "__dlpack__");
  if (!has_dlpack && nb::hasattr(obj, "__cuda_array_interface__")) return from_cuda_array_interface(obj, what);
  nb::ndarray<nb::ro> arr;
  if (!nb::try_cast(obj, arr, false)) {
    const std::string type = nb::cast<std::string>(nb::str(obj.type().attr("__name__")));
    if (has_dlpack) {
      try {
        obj.attr("__dlpack__")();  // the producer's reason (e.g. a tensor requiring grad)
      } catch (nb::python_error& e) {
        if (!e.matches(PyExc_BufferError)) throw;
        throw nb::type_error((std::string(what) + ": this " + type + " cannot be exported as an array (" +
                              nb::cast<std::string>(nb::str(e.value())) + ")")
                                 .c_str());
      }
    }
    throw nb::type_error((std::string(what) + " must be an array (NumPy, PyTorch, CuPy, or any DLPack / "
                          "__cuda_array_interface__ object), got " + type)
                             .c_str());
  }
  ArrayRef a;
  a.data = arr.data();
  a.code = arr.dtype().code;
  a.bits = arr.dtype().bits;
  if (arr.dtype().lanes != 1) throw nb::type_error((std::string(what) + ": vector dtypes are not supported").c_str());
  for (size_t d = 0; d < arr.ndim(); ++d) a.shape.push_back(int64_t(arr.shape(d)));
  if (arr.stride_ptr()) {
    for (size_t d = 0; d < arr.ndim(); ++d) a.strides.push_back(arr.stride(d));
  } else {
    a.strides = contiguous_strides(a.shape);
  }
  switch (arr.device_type()) {
    case nb::device::cpu::value:
    case nb::device::cuda_host::value: a.on_device = false; break;
    case nb::device::cuda::value:
    case nb::device::cuda_managed::value: a.on_device = true; break;
    default:
      throw nb::value_error((std::string(what) + " is on a device cutrace does not support (DLPack device type " +
                             std::to_string(arr.device_type()) + "); pass host or CUDA arrays")
                                .c_str());
  }
  a.device_id = arr.device_id();
  a.keep = std::move(arr);
  return a;
}

RaysView rays_view(const ArrayRef& a, const char* what, int64_t width, DeviceKind device) {
  const std::string name(what);
  if (!a.is_float32())
    throw nb::type_error((name + " must be float32, got " + a.dtype_str() +
                          " (cutrace does not convert silently; e.g. rays.astype(numpy.float32) or rays.float())")
                             .c_str());
  if (a.shape.empty() || a.shape.back() != width)
    throw nb::value_error((name + " must have shape (..., " + std::to_string(width) + ")" +
                           (width == 6 ? " [origin xyz, direction xyz]" : " [origin xyz, tmin, direction xyz, tmax]") +
                           ", got shape " + a.shape_str())
                              .c_str());
  if (a.on_device && device == DeviceKind::Cpu)
    throw nb::value_error((name + " are on " + a.device_str() +
                           " but the scene is on the CPU: create it with RaycastingScene(device='cuda'), or pass host arrays")
                              .c_str());
  if (a.on_device && a.device_id != 0)
    throw nb::value_error((name + " are on " + a.device_str() + "; cutrace runs on cuda:0").c_str());
  // flatten the leading dimensions into one ray stride (size-1 dimensions do not matter)
  const size_t lead = a.shape.size() - 1;
  size_t n = 1;
  for (size_t d = 0; d < lead; ++d) n *= size_t(a.shape[d]);
  int64_t ray_stride = width, expected = 0;
  bool first = true;
  for (size_t d = lead; n > 0 && d-- > 0;) {
    if (a.shape[d] == 1) continue;
    if (first) ray_stride = a.strides[d];
    else if (a.strides[d] != expected)
      throw nb::value_error((name + ": the leading dimensions of this strided view cannot be flattened without a copy; "
                             "pass a contiguous array (numpy.ascontiguousarray(rays), rays.contiguous())")
                                .c_str());
    first = false;
    expected = a.strides[d] * a.shape[d];
  }
  if (n > 0xFFFFFFFFull) throw nb::value_error((name + ": at most 2^32 - 1 rays per call").c_str());
  return RaysView{static_cast<const float*>(a.data), n, ray_stride, a.strides.back(), a.on_device};
}

void require_shape(const ArrayRef& a, const char* what, size_t ndim, int64_t last, const char* expected) {
  if (a.shape.size() != ndim || (last > 0 && a.shape.back() != last))
    throw nb::value_error((std::string(what) + " must have shape " + expected + ", got shape " + a.shape_str()).c_str());
}

std::vector<float> float32_elements(const ArrayRef& a, const char* what) {
  if (!a.is_float32())
    throw nb::type_error((std::string(what) + " must be float32, got " + a.dtype_str() +
                          " (cutrace does not convert silently; e.g. .astype(numpy.float32))")
                             .c_str());
  std::vector<uint8_t> staging;
  const uint8_t* base = host_base(a, staging);
  std::vector<float> out(a.size());
  for_each_element(a, base, [&](size_t k, const uint8_t* p) { std::memcpy(&out[k], p, sizeof(float)); });
  return out;
}

std::vector<int64_t> integer_elements(const ArrayRef& a, const char* what) {
  if (!a.is_integer() || (a.bits != 8 && a.bits != 16 && a.bits != 32 && a.bits != 64))
    throw nb::type_error((std::string(what) + " must be an integer array (uint32 as in Open3D, or int32 / int64), got " +
                          a.dtype_str())
                             .c_str());
  std::vector<uint8_t> staging;
  const uint8_t* base = host_base(a, staging);
  std::vector<int64_t> out(a.size());
  const bool is_signed = a.code == uint8_t(dtype_code::Int);
  const unsigned bits = a.bits;
  for_each_element(a, base, [&](size_t k, const uint8_t* p) {
    int64_t v = 0;
    switch (bits) {
      case 8: v = is_signed ? int64_t(*reinterpret_cast<const int8_t*>(p)) : int64_t(*p); break;
      case 16: {
        uint16_t u;
        std::memcpy(&u, p, 2);
        v = is_signed ? int64_t(int16_t(u)) : int64_t(u);
        break;
      }
      case 32: {
        uint32_t u;
        std::memcpy(&u, p, 4);
        v = is_signed ? int64_t(int32_t(u)) : int64_t(u);
        break;
      }
      default: {
        uint64_t u;
        std::memcpy(&u, p, 8);
        v = is_signed || u <= uint64_t(std::numeric_limits<int64_t>::max()) ? int64_t(u)
                                                                            : std::numeric_limits<int64_t>::max();
      }
    }
    out[k] = v;
  });
  return out;
}

// ---- results

ResultBlock::ResultBlock(size_t bytes, bool on_device) : on_device_(on_device) {
  if (on_device) {
    data_ = static_cast<uint8_t*>(device_alloc(bytes, "results"));
  } else {
    require_host_memory("results", bytes);
    data_ = static_cast<uint8_t*>(std::malloc(std::max<size_t>(bytes, 1)));
    if (!data_) throw host_out_of_memory("results", bytes);
  }
}
ResultBlock::~ResultBlock() {
  if (!data_) return;
  if (on_device_) device_free(data_);
  else std::free(data_);
}
ResultBlock::ResultBlock(ResultBlock&& o) noexcept : data_(o.data_), on_device_(o.on_device_) { o.data_ = nullptr; }
ResultBlock& ResultBlock::operator=(ResultBlock&& o) noexcept {
  std::swap(data_, o.data_);
  std::swap(on_device_, o.on_device_);
  return *this;
}
nb::capsule ResultBlock::release_to_capsule() {
  uint8_t* p = data_;
  data_ = nullptr;
  if (on_device_) return nb::capsule(p, [](void* q) noexcept { device_free(q); });
  return nb::capsule(p, [](void* q) noexcept { std::free(q); });
}

Framework framework_of(nb::handle obj) {
  const std::string mod = nb::cast<std::string>(nb::str(obj.type().attr("__module__")));
  const std::string top = mod.substr(0, mod.find('.'));
  if (top == "torch") return Framework::PyTorch;
  if (top == "cupy") return Framework::CuPy;
  if (top == "jax" || top == "jaxlib") return Framework::Jax;
  return Framework::Other;
}

std::vector<nb::object> result_arrays(ResultBlock& block, const Field* fields, size_t num_fields,
                                      const std::vector<size_t>& lead, size_t records, Framework fw) {
  const bool dev = block.on_device();
  uint8_t* base = block.data();
  const nb::capsule owner = block.release_to_capsule();
  std::vector<size_t> offsets;
  {
    size_t bytes = 0;
    for (size_t k = 0; k < num_fields; ++k) {
      const size_t off = (bytes + BlockLayout::kAlign - 1) / BlockLayout::kAlign * BlockLayout::kAlign;
      offsets.push_back(off);
      bytes = off + records * fields[k].inner * dtype_size(fields[k].dtype);
    }
  }
  std::vector<nb::object> out;
  for (size_t k = 0; k < num_fields; ++k) {
    const Field& f = fields[k];
    std::vector<size_t> shape = lead;
    if (f.inner > 1) shape.push_back(f.inner);
    const nb::dlpack::dtype dt = f.dtype == DType::Float32  ? nb::dtype<float>()
                                 : f.dtype == DType::UInt32 ? nb::dtype<uint32_t>()
                                 : f.dtype == DType::Int32  ? nb::dtype<int32_t>()
                                                            : nb::dtype<bool>();
    void* p = base + offsets[k];
    if (!dev) {
      out.push_back(nb::ndarray<nb::numpy>(p, shape.size(), shape.data(), owner, nullptr, dt).cast());
      continue;
    }
    const int cuda = nb::device::cuda::value;
    switch (fw) {
      case Framework::PyTorch:
        out.push_back(nb::ndarray<nb::pytorch>(p, shape.size(), shape.data(), owner, nullptr, dt, cuda).cast());
        break;
      case Framework::CuPy:
        out.push_back(nb::ndarray<nb::cupy>(p, shape.size(), shape.data(), owner, nullptr, dt, cuda).cast());
        break;
      case Framework::Jax:
        out.push_back(nb::ndarray<nb::jax>(p, shape.size(), shape.data(), owner, nullptr, dt, cuda).cast());
        break;
      case Framework::Other:
        out.push_back(nb::ndarray<nb::array_api>(p, shape.size(), shape.data(), owner, nullptr, dt, cuda).cast());
        break;
    }
  }
  return out;
}

}  // namespace cutrace::py
