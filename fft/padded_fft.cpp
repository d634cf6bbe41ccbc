#include "fft/padded_fft.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

namespace tomo {

namespace {

Index round_up(Index n, Index m) { return (n + m - 1) / m * m; }

}  // namespace

template <class T>
PaddedFft<T>::PaddedFft(int nx, int ny, std::vector<Size> sizes, int threads,
                        const FftPlanning& planning, SpectrumLayout layout)
    : nx_(nx),
      ny_(ny),
      nxc_(nx / 2 + 1),
      threads_(std::max(1, threads)),
      layout_(layout),
      sizes_(std::move(sizes)) {
  if (nx < 2 || ny < 2 || nx % 2 != 0)
    throw std::invalid_argument("PaddedFft: the grid must be even in x and at least 2 x 2, got " +
                                std::to_string(nx) + " x " + std::to_string(ny));
  Index offset = 0;
  for (std::size_t a = 0; a < sizes_.size(); ++a) {
    const Size s = sizes_[a];
    if (s.nx < 1 || s.ny < 1 || s.nx > nx || s.ny > ny)
      throw std::invalid_argument("PaddedFft: array " + std::to_string(a) + " is " +
                                  std::to_string(s.nx) + " x " + std::to_string(s.ny) +
                                  ", expected 1 x 1 up to the grid's " + std::to_string(nx) +
                                  " x " + std::to_string(ny));
    compact_offset_.push_back(offset);
    offset += Index(s.nx) * s.ny;
    row_first_.push_back(Index(row_tasks_.size()));
    column_first_.push_back(Index(column_tasks_.size()));
    for (int j = 0; j < s.ny; j += kChunk)
      row_tasks_.push_back({int(a), j, std::min(kChunk, s.ny - j)});
    for (int p = 0; p < nxc_; p += kChunk)
      column_tasks_.push_back({int(a), p, std::min(kChunk, nxc_ - p)});
  }
  row_first_.push_back(Index(row_tasks_.size()));
  column_first_.push_back(Index(column_tasks_.size()));
  partition_arrays();
  if (layout_ == SpectrumLayout::automatic)
    layout_ = Index(ny_) * nxc_ > kColumnsAbove ? SpectrumLayout::columns : SpectrumLayout::rows;
  const bool by_columns = layout_ == SpectrumLayout::columns;
  // 8 complex values are 64 bytes in float: every array's spectrum, and every chunk of 8 rows
  // or columns, starts on that boundary.
  plane_ = round_up(Index(ny_) * nxc_, kChunk);
  rows_ = FftwBuffer<Complex>(std::size_t(plane_ * arrays()));
  spectrum_ = FftwBuffer<Complex>(std::size_t(plane_ * arrays()));
  scratch_ = FftwBuffer<T>(std::size_t(threads_) * kChunk * nx_);

  T* real = scratch_.data();
  auto* rows = reinterpret_cast<FftwComplex*>(rows_.data());
  auto* spec = reinterpret_cast<FftwComplex*>(spectrum_.data());
  // The plans are made on the buffers' starts; every chunk must share their alignment.
  bool aligned = true;
  const int a_real = Traits::alignment_of(real);
  const int a_complex = Traits::alignment_of(reinterpret_cast<T*>(rows));
  for (int t = 0; t < threads_; ++t)
    aligned = aligned && Traits::alignment_of(real + Index(t) * kChunk * nx_) == a_real;
  for (const Task& task : row_tasks_)
    aligned =
        aligned && Traits::alignment_of(reinterpret_cast<T*>(rows_.data() + task.array * plane_ +
                                                             row_start(task.start))) == a_complex;
  for (const Task& task : column_tasks_)
    aligned = aligned &&
              Traits::alignment_of(reinterpret_cast<T*>(rows_.data() + task.array * plane_ +
                                                        column_start(task.start))) == a_complex;
  FftwPlanningSession<T> session(planning);
  const unsigned flags = session.flags() | (aligned ? 0u : FFTW_UNALIGNED);
  Traits::threads(1);
  const int n_row[1] = {nx_};
  const int n_column[1] = {ny_};
  auto plan_for = [&](int count) {
    if (row_forward_[count] != nullptr) return;
    // A row's frequencies are `row_stride` apart, the chunk's rows `row_dist`; a column's
    // values `stride` apart, the chunk's columns `dist`.
    const int row_stride = by_columns ? ny_ : 1, row_dist = by_columns ? 1 : nxc_;
    const int stride = by_columns ? 1 : nxc_, dist = by_columns ? ny_ : 1;
    row_forward_[count] = Traits::many_r2c(1, n_row, count, real, nullptr, 1, nx_, rows, nullptr,
                                           row_stride, row_dist, flags);
    row_inverse_[count] = Traits::many_c2r(1, n_row, count, spec, nullptr, row_stride, row_dist,
                                           real, nullptr, 1, nx_, flags | FFTW_DESTROY_INPUT);
    columns_forward_[count] =
        Traits::many_dft(1, n_column, count, rows, nullptr, stride, dist, spec, nullptr, stride,
                         dist, FFTW_FORWARD, flags | FFTW_PRESERVE_INPUT);
    columns_inverse_[count] = Traits::many_dft(1, n_column, count, spec, nullptr, stride, dist,
                                               spec, nullptr, stride, dist, FFTW_BACKWARD, flags);
    if (row_forward_[count] == nullptr || row_inverse_[count] == nullptr ||
        columns_forward_[count] == nullptr || columns_inverse_[count] == nullptr)
      throw std::runtime_error("PaddedFft: FFTW planning failed");
  };
  try {
    for (const Task& task : row_tasks_) plan_for(task.count);
    for (const Task& task : column_tasks_) plan_for(task.count);
    session.commit();
  } catch (...) {
    destroy_plans();  // the session still holds the planner lock
    throw;
  }
  // FFTW_MEASURE writes into the buffers while planning; the padding must start out zero.
  std::memset(static_cast<void*>(rows_.data()), 0, sizeof(Complex) * rows_.size());
}

template <class T>
void PaddedFft<T>::partition_arrays() {
  // An array's work, in units of one complex point of a column transform: its rows' real
  // transforms (nx reals, about half a complex transform of nx points each) and its nxc
  // column transforms of ny points.
  const double row = 0.5 * nx_ * std::log2(double(nx_)), column = ny_ * std::log2(double(ny_));
  std::vector<double> cost;
  double total = 0.0, largest = 0.0;
  for (const Size& s : sizes_) {
    cost.push_back(s.ny * row + nxc_ * column);
    total += cost.back();
    largest = std::max(largest, cost.back());
  }
  // The contiguous split of the arrays over the threads with the smallest largest part: the
  // smallest bound for which the greedy packing needs at most threads_ parts.
  auto parts_within = [&](double bound, std::vector<int>* first) {
    int parts = 1;
    double sum = 0.0;
    if (first != nullptr) *first = {0};
    for (int a = 0; a < arrays(); ++a) {
      if (sum + cost[std::size_t(a)] > bound) {
        ++parts;
        sum = 0.0;
        if (first != nullptr) first->push_back(a);
      }
      sum += cost[std::size_t(a)];
    }
    return parts;
  };
  double lo = std::max(largest, total / threads_), hi = total;
  for (int k = 0; k < 50; ++k) {
    const double mid = 0.5 * (lo + hi);
    (parts_within(mid, nullptr) <= threads_ ? hi : lo) = mid;
  }
  // Worth it only when the parts are close to even: otherwise the two passes over all tasks
  // balance better, for a barrier between them.
  if (threads_ < 2 || hi > kOwnedBalance * total / threads_) return;
  parts_within(hi, &owned_first_);
  owned_first_.resize(std::size_t(threads_), arrays());
  owned_first_.push_back(arrays());
}

template <class T>
template <class U>
void PaddedFft<T>::forward_rows(const Task& task, const U* in, T* scratch) const noexcept {
  const Size s = sizes_[task.array];
  const U* src = in + compact_offset_[task.array] + Index(task.start) * s.nx;
  for (int j = 0; j < task.count; ++j) {
    T* row = scratch + Index(j) * nx_;
    for (int i = 0; i < s.nx; ++i) row[i] = static_cast<T>(src[Index(j) * s.nx + i]);
    std::fill(row + s.nx, row + nx_, T(0));
  }
  Complex* out = rows_.data() + task.array * plane_ + row_start(task.start);
  Traits::execute_r2c(row_forward_[task.count], scratch, reinterpret_cast<FftwComplex*>(out));
}

template <class T>
void PaddedFft<T>::forward_columns(const Task& task) const noexcept {
  const Index at = task.array * plane_ + column_start(task.start);
  Traits::execute_dft(columns_forward_[task.count],
                      reinterpret_cast<FftwComplex*>(rows_.data() + at),
                      reinterpret_cast<FftwComplex*>(spectrum_.data() + at));
}

template <class T>
void PaddedFft<T>::inverse_columns(const Task& task) const noexcept {
  auto* at = reinterpret_cast<FftwComplex*>(spectrum_.data() + task.array * plane_ +
                                            column_start(task.start));
  Traits::execute_dft(columns_inverse_[task.count], at, at);
}

template <class T>
template <class U>
void PaddedFft<T>::inverse_rows(const Task& task, U* out, T scale, T* scratch) const noexcept {
  const Size s = sizes_[task.array];
  Complex* src = spectrum_.data() + task.array * plane_ + row_start(task.start);
  Traits::execute_c2r(row_inverse_[task.count], reinterpret_cast<FftwComplex*>(src), scratch);
  U* dst = out + compact_offset_[task.array] + Index(task.start) * s.nx;
  for (int j = 0; j < task.count; ++j) {
    const T* row = scratch + Index(j) * nx_;
    for (int i = 0; i < s.nx; ++i) dst[Index(j) * s.nx + i] = static_cast<U>(row[i] * scale);
  }
}

template <class T>
void PaddedFft<T>::destroy_plans() noexcept {
  for (auto* plans : {&row_forward_, &row_inverse_, &columns_forward_, &columns_inverse_})
    for (Plan& p : *plans) {
      if (p != nullptr) Traits::destroy(p);
      p = nullptr;
    }
}

template <class T>
PaddedFft<T>::~PaddedFft() {
  const auto lock = lock_fftw_planner();
  destroy_plans();
}

template <class T>
template <class U>
void PaddedFft<T>::forward(const U* in) const noexcept {
  const Index n_rows = Index(row_tasks_.size()), n_columns = Index(column_tasks_.size());
#pragma omp parallel num_threads(threads_)
  {
    const int thread = omp_get_thread_num();
    T* scratch = scratch_.data() + Index(thread) * kChunk * nx_;
    // The split by arrays needs the team it was made for: a region given fewer threads
    // (nested in another, or under a thread limit) splits each pass over its tasks.
    if (!owned_first_.empty() && omp_get_num_threads() == threads_) {
      // Each thread its own arrays, both passes, with no barrier between them.
      for (int a = owned_first_[thread]; a < owned_first_[thread + 1]; ++a) {
        for (Index t = row_first_[a]; t < row_first_[a + 1]; ++t)
          forward_rows(row_tasks_[t], in, scratch);
        for (Index t = column_first_[a]; t < column_first_[a + 1]; ++t)
          forward_columns(column_tasks_[t]);
      }
    } else {
#pragma omp for schedule(static)
      for (Index t = 0; t < n_rows; ++t) forward_rows(row_tasks_[t], in, scratch);
#pragma omp for schedule(static)
      for (Index t = 0; t < n_columns; ++t) forward_columns(column_tasks_[t]);
    }
  }
}

template <class T>
template <class U>
void PaddedFft<T>::inverse(U* out, T scale) const noexcept {
  const Index n_rows = Index(row_tasks_.size()), n_columns = Index(column_tasks_.size());
#pragma omp parallel num_threads(threads_)
  {
    const int thread = omp_get_thread_num();
    T* scratch = scratch_.data() + Index(thread) * kChunk * nx_;
    if (!owned_first_.empty() && omp_get_num_threads() == threads_) {
      for (int a = owned_first_[thread]; a < owned_first_[thread + 1]; ++a) {
        for (Index t = column_first_[a]; t < column_first_[a + 1]; ++t)
          inverse_columns(column_tasks_[t]);
        for (Index t = row_first_[a]; t < row_first_[a + 1]; ++t)
          inverse_rows(row_tasks_[t], out, scale, scratch);
      }
    } else {
#pragma omp for schedule(static)
      for (Index t = 0; t < n_columns; ++t) inverse_columns(column_tasks_[t]);
#pragma omp for schedule(static)
      for (Index t = 0; t < n_rows; ++t) inverse_rows(row_tasks_[t], out, scale, scratch);
    }
  }
}

template class PaddedFft<float>;
template class PaddedFft<double>;
template void PaddedFft<float>::forward(const float*) const noexcept;
template void PaddedFft<float>::forward(const double*) const noexcept;
template void PaddedFft<float>::inverse(float*, float) const noexcept;
template void PaddedFft<float>::inverse(double*, float) const noexcept;
template void PaddedFft<double>::forward(const double*) const noexcept;
template void PaddedFft<double>::inverse(double*, double) const noexcept;

}  // namespace tomo
