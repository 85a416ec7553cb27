#pragma once
/// \file cuda_util.h
/// CUDA helpers (host side) for the backend and for CUDA code built on the library (the Python
/// module's kernels): checked calls, RAII device buffers with out-of-memory errors that name needed
/// and free bytes, event timers. Needs the CUDA runtime headers: include it from CUDA sources only.
#include <cuda_runtime.h>

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "cutrace/core/error.h"

namespace cutrace::cuda {

/// Throws cutrace::Error "what: <CUDA error name>: <description>" unless e == cudaSuccess.
void check(cudaError_t e, const char* what);
/// Checks the launch (cudaGetLastError) of kernel `what`.
void check_launch(const char* what);
/// Whether a CUDA device can be used; when not, `*reason` (if given) says why.
bool device_usable(std::string* reason);
/// Throws cutrace::Error unless CUDA is usable and device `index` exists (check_device).
void require_device(int index = 0);

/// Makes device `index` current for a scope (after require_device(index)) and restores the
/// caller's current device at its end: a Tracer or render call runs on its own device without
/// changing the process's device for anyone else.
class DeviceScope {
 public:
  explicit DeviceScope(int index);
  ~DeviceScope();
  DeviceScope(const DeviceScope&) = delete;
  DeviceScope& operator=(const DeviceScope&) = delete;

 private:
  int previous_ = -1;
};

/// Makes device `index` current for its lifetime without throwing, for destructors that free
/// device memory where it lives: if the switch fails, the calls run on the current device.
class QuietDeviceScope {
 public:
  explicit QuietDeviceScope(int index) noexcept;
  ~QuietDeviceScope();
  QuietDeviceScope(const QuietDeviceScope&) = delete;
  QuietDeviceScope& operator=(const QuietDeviceScope&) = delete;

 private:
  int previous_ = -1;
  bool switched_ = false;
};

/// The current device (cudaGetDevice).
int current_device();

/// Device memory of `count` T, uninitialised. Allocation failure → OutOfMemoryError.
template <class T>
class DeviceBuffer {
 public:
  DeviceBuffer() = default;
  DeviceBuffer(size_t count, const char* what) { allocate(count, what); }
  ~DeviceBuffer() { release(); }
  DeviceBuffer(DeviceBuffer&& o) noexcept : ptr_(std::exchange(o.ptr_, nullptr)), count_(std::exchange(o.count_, 0)) {}
  DeviceBuffer& operator=(DeviceBuffer&& o) noexcept {
    release();
    ptr_ = std::exchange(o.ptr_, nullptr);
    count_ = std::exchange(o.count_, 0);
    return *this;
  }
  DeviceBuffer(const DeviceBuffer&) = delete;
  DeviceBuffer& operator=(const DeviceBuffer&) = delete;

  void allocate(size_t count, const char* what);
  /// Grows to at least `count` elements (contents not kept).
  void reserve(size_t count, const char* what) {
    if (count > count_) allocate(count, what);
  }
  void upload(const T* host, size_t count, cudaStream_t s = nullptr) {
    check(cudaMemcpyAsync(ptr_, host, count * sizeof(T), cudaMemcpyHostToDevice, s), "cudaMemcpy to device");
  }
  void download(T* host, size_t count, cudaStream_t s = nullptr) const {
    check(cudaMemcpyAsync(host, ptr_, count * sizeof(T), cudaMemcpyDeviceToHost, s), "cudaMemcpy to host");
  }
  T* get() const { return ptr_; }
  size_t size() const { return count_; }
  size_t bytes() const { return count_ * sizeof(T); }
  void release() {
    if (ptr_) cudaFree(ptr_);
    ptr_ = nullptr;
    count_ = 0;
  }

 private:
  T* ptr_ = nullptr;
  size_t count_ = 0;
};

/// cudaMalloc that throws OutOfMemoryError(what, bytes, free) on failure.
void* device_malloc(size_t bytes, const char* what);

template <class T>
void DeviceBuffer<T>::allocate(size_t count, const char* what) {
  release();
  if (count == 0) return;
  ptr_ = static_cast<T*>(device_malloc(count * sizeof(T), what));
  count_ = count;
}

template <class T>
DeviceBuffer<T> to_device(const std::vector<T>& v, const char* what) {
  DeviceBuffer<T> b(v.size(), what);
  if (!v.empty()) b.upload(v.data(), v.size());
  return b;
}

/// Times GPU work on a stream with a pair of events.
class EventTimer {
 public:
  EventTimer();
  ~EventTimer();
  void start(cudaStream_t s);
  /// Stops, waits for the stop event and returns elapsed milliseconds.
  double stop(cudaStream_t s);

 private:
  cudaEvent_t begin_{}, end_{};
};

}  // namespace cutrace::cuda
