// Batched 2-D real FFTs of small arrays zero-padded into one common periodic grid, with the
// padding pruned from the row pass.
//
// The Fourier preconditioner embeds every layer (nx_a x ny_a nodes) at the origin of a common
// nx x ny grid, which the largest layer sets; on the ELT cases the low layers fill a ninth of
// it. A 2-D transform is a pass of row transforms (along x) and a pass of column transforms
// (along y). Here the row pass skips the rows that are all padding: going forward they are zero
// and transform to zero; coming back they are not wanted. That removes a quarter of the
// arithmetic on `elt_8lgs_ring300` (counted; the time against FFTW's own threaded 2-D
// transforms of the padded grid, BM_PaddedFft against BM_Fft, is in bench/RESULTS.md), and
// the zero padding is never written, so nothing is cleared per call.
//
//   forward:  compact arrays -> the ny_a rows, padded to nx, r2c -> every column c2c (forward),
//             out of place, into the spectrum;
//   inverse:  every column c2c (backward), in place -> the ny_a rows c2r -> the first nx_a values
//             of each row, times `scale`, into the compact arrays. Unnormalised, as FFTW's.
//
// The compact arrays may be of another precision than the transforms (U = double for
// PaddedFft<float>: a double solver's vectors with float transforms). They are converted
// where they are copied into and out of the padded rows, which the transforms do anyway.
//
// The spectra are stored row by row or column by column (SpectrumLayout): by rows the column
// transforms run on strided data, by columns the row transforms do (each row's frequencies
// ny apart). Which is faster depends on the grid: FFTW copies long strided columns through
// buffers, so columns win on `elt_8lgs_ring300` (360-point columns) and rows on
// `elt_8lgs_narrow` (128-point columns, which FFTW runs well strided; bench/RESULTS.md).
//
// The work is cut into chunks of 8 rows and 8 columns, each run by a single-threaded FFTW plan
// (new-array execution) inside one OpenMP loop per pass, so the chunks, and the results, do not
// depend on the thread count. Every chunk starts on a 64-byte boundary, as the plans were made.
#pragma once

#include <array>
#include <complex>
#include <utility>
#include <vector>

#include "core/types.hpp"
#include "fft/fftw_plan.hpp"

namespace tomo {

enum class SpectrumLayout {
  automatic,  // columns where the half spectrum holds more than kColumnsAbove values, else rows
  rows,       // frequency (p, q) at q * nxc + p
  columns,    // frequency (p, q) at p * ny + q
};

template <class T>
class PaddedFft {
 public:
  using Complex = std::complex<T>;
  using Traits = FftwTraits<T>;
  struct Size {
    int nx, ny;  // one array's extent, x fastest; at most the common grid's
  };

  // Arrays are given in the order they lie, one after another, in the compact buffers.
  // Between the grids measured (`BM_PaddedFft_rows` against `BM_PaddedFft_columns`,
  // bench/RESULTS.md): ring300's 360 x 181 half spectrum and wide's 180 x 91 (16,380 values)
  // are faster by columns, narrow's 128 x 76 (9,728) by rows.
  static constexpr Index kColumnsAbove = 12000;

  PaddedFft(int nx, int ny, std::vector<Size> sizes, int threads, const FftPlanning& planning = {},
            SpectrumLayout layout = SpectrumLayout::automatic);
  PaddedFft(const PaddedFft&) = delete;
  PaddedFft& operator=(const PaddedFft&) = delete;
  ~PaddedFft();

  [[nodiscard]] int nx() const { return nx_; }
  [[nodiscard]] int ny() const { return ny_; }
  [[nodiscard]] int nxc() const { return nxc_; }  // nx / 2 + 1, the half-spectrum width
  [[nodiscard]] int arrays() const { return int(sizes_.size()); }
  [[nodiscard]] SpectrumLayout layout() const { return layout_; }  // rows or columns
  // Whether each thread runs both passes of its own arrays (see owned_first_).
  [[nodiscard]] bool split_by_arrays() const { return !owned_first_.empty(); }
  // Complex values from one array's spectrum to the next: ny * nxc rounded up to a multiple
  // of 8 (the values past ny * nxc are scratch).
  [[nodiscard]] Index plane() const { return plane_; }
  // Array a's frequency (p, q), p < nxc, q < ny, is spectrum()[a * plane() + at(p, q)].
  [[nodiscard]] Complex* spectrum() const { return spectrum_.data(); }
  [[nodiscard]] Index at(int p, int q) const {
    return layout_ == SpectrumLayout::columns ? Index(p) * ny_ + q : Index(q) * nxc_ + p;
  }
  // The frequency (p, q) stored at offset f < ny * nxc of an array's spectrum.
  [[nodiscard]] std::pair<int, int> frequency(Index f) const {
    if (layout_ == SpectrumLayout::columns) return {int(f / ny_), int(f % ny_)};
    return {int(f % nxc_), int(f / nxc_)};
  }

  // The buffers' bytes (spectra, row-pass output, per-thread scratch).
  [[nodiscard]] std::size_t memory_bytes() const {
    return sizeof(Complex) * (rows_.size() + spectrum_.size()) + sizeof(T) * scratch_.size();
  }

  // U: T, or double (explicitly instantiated for both).
  template <class U>
  void forward(const U* in) const noexcept;
  template <class U>
  void inverse(U* out, T scale) const noexcept;

 private:
  static constexpr int kChunk = 8;
  struct Task {
    int array, start, count;  // rows (row pass) or columns (column pass) [start, start + count)
  };
  using Plan = typename Traits::Plan;
  using FftwComplex = typename Traits::Complex;
  void destroy_plans() noexcept;  // under the planner lock
  // owned_first_: each thread's arrays, when a contiguous split of them over the threads is
  // within kOwnedBalance of even (a thread then runs both passes of its arrays with no barrier
  // between them); else empty, and each pass is split over all the tasks.
  static constexpr double kOwnedBalance = 1.08;
  void partition_arrays();
  template <class U>
  void forward_rows(const Task& task, const U* in, T* scratch) const noexcept;
  void forward_columns(const Task& task) const noexcept;
  void inverse_columns(const Task& task) const noexcept;
  template <class U>
  void inverse_rows(const Task& task, U* out, T scale, T* scratch) const noexcept;
  // Where row q's and column p's values start in an array's spectrum.
  [[nodiscard]] Index row_start(int q) const {
    return layout_ == SpectrumLayout::columns ? Index(q) : Index(q) * nxc_;
  }
  [[nodiscard]] Index column_start(int p) const {
    return layout_ == SpectrumLayout::columns ? Index(p) * ny_ : Index(p);
  }

  int nx_, ny_, nxc_;
  int threads_;
  SpectrumLayout layout_;
  std::vector<Size> sizes_;
  std::vector<Index> compact_offset_;
  Index plane_ = 0;
  FftwBuffer<Complex> rows_;      // after the row pass; rows q >= ny_a stay zero
  FftwBuffer<Complex> spectrum_;  // arrays * plane_
  FftwBuffer<T> scratch_;         // per thread: kChunk padded rows
  std::vector<Task> row_tasks_, column_tasks_;
  std::vector<Index> row_first_, column_first_;  // array a's tasks: [first[a], first[a + 1])
  std::vector<int> owned_first_;                 // thread t's arrays: [first[t], first[t + 1])
  // Indexed by the chunk's count (1..kChunk); null where no chunk has that count.
  std::array<Plan, kChunk + 1> row_forward_{}, row_inverse_{}, columns_forward_{},
      columns_inverse_{};
};

}  // namespace tomo
