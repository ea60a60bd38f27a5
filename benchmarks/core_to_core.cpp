// What a cache line costs when the other core wrote it: the reason the wavefront gives each
// thread the blocks its schedule(static) loops handle (pair_loop.hpp, wavefront_shares).
//
// 1. Round trip: two threads pinned to cores 0 and 1 hand a flag back and forth.
// 2. Reads: a buffer is written (every double incremented) by a thread pinned to core 1 or to
//    core 0, then summed by core 0 with four accumulators; ns per 64-byte line, median of 50
//    repetitions, for buffers that fit one core's L2 and ones that do not.
//
// Built with the benchmarks (SPHFLUME_BUILD_BENCHMARKS); run (Linux, two cores or more):
//   build/cpp/core_to_core          a markdown table (benchmarks/results/core_to_core.md
//                                   quotes runs of both kinds)
//   build/cpp/core_to_core --json   one line, for a benchmark's record of each round: the
//                                   round trip and the 768 KB read ratio (other / own core)
// On a virtual machine the two cores may share a last-level cache at one moment and not at
// the next (the host moves them, seen here from one probe to the next, seconds apart): the
// read ratio tells which (0.96-1.17 when they share one, 2.0-2.6 when not; the round trip
// 97-133 and 429-507 ns; a sample between the two straddles a move).
#include <pthread.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <thread>
#include <vector>

namespace {

void pin(int core) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(static_cast<std::size_t>(core), &set);
  pthread_setaffinity_np(pthread_self(), sizeof set, &set);
}

double now_ns() {
  return std::chrono::duration<double, std::nano>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

double round_trip_ns(int trips) {
  alignas(64) static std::atomic<int> flag{0};
  flag.store(0);
  std::thread other([&] {
    pin(1);
    for (int i = 0; i < trips; ++i) {
      while (flag.load(std::memory_order_acquire) != 2 * i + 1) {
      }
      flag.store(2 * i + 2, std::memory_order_release);
    }
  });
  pin(0);
  const double t0 = now_ns();
  for (int i = 0; i < trips; ++i) {
    flag.store(2 * i + 1, std::memory_order_release);
    while (flag.load(std::memory_order_acquire) != 2 * i + 2) {
    }
  }
  const double t1 = now_ns();
  other.join();
  return (t1 - t0) / trips;
}

// ns per line for core 0 to read `kb` KB last written by core `writer`.
double read_ns(std::size_t kb, int writer, double& sink, int reps = 50) {
  const std::size_t n = kb * 1024 / sizeof(double);
  std::vector<double> buf(n, 1.0);
  std::vector<double> times;
  for (int rep = 0; rep < reps; ++rep) {
    std::thread w([&] {
      pin(writer);
      for (std::size_t i = 0; i < n; ++i) buf[i] += 1;
    });
    w.join();
    pin(0);
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    const double t0 = now_ns();
    for (std::size_t i = 0; i < n; i += 4) {
      s0 += buf[i];
      s1 += buf[i + 1];
      s2 += buf[i + 2];
      s3 += buf[i + 3];
    }
    times.push_back((now_ns() - t0) / static_cast<double>(n / 8));
    sink += s0 + s1 + s2 + s3;
  }
  const auto mid = times.begin() + static_cast<std::ptrdiff_t>(times.size() / 2);
  std::nth_element(times.begin(), mid, times.end());
  return *mid;
}

}  // namespace

int main(int argc, char** argv) {
  if (std::thread::hardware_concurrency() < 2) {
    std::fprintf(stderr, "core_to_core: needs two cores\n");
    return 1;
  }
  double sink = 0;
  if (argc > 1 && std::strcmp(argv[1], "--json") == 0) {
    const double trip = round_trip_ns(20000);
    const double other = read_ns(768, 1, sink, 15), own = read_ns(768, 0, sink, 15);
    std::printf("{\"round_trip_ns\": %.0f, \"read_768kb_other_ns\": %.2f, "
                "\"read_768kb_own_ns\": %.2f, \"read_ratio\": %.2f}\n",
                trip, other, own, other / own);
    return sink == 0 ? 1 : 0;
  }
  std::printf("# Core to core\n\n");
  std::printf("Produced by `benchmarks/core_to_core.cpp` (its header says how).\n\n");
  std::printf("- flag round trip between cores 0 and 1: %.0f ns\n\n", round_trip_ns(200000));
  std::printf("| buffer | written by core 1, read by core 0 [ns per line] | written and read by core 0 [ns per line] | ratio |\n");
  std::printf("|---:|---:|---:|---:|\n");
  for (std::size_t kb : {std::size_t(256), std::size_t(768), std::size_t(4096), std::size_t(16384)}) {
    const double other = read_ns(kb, 1, sink), own = read_ns(kb, 0, sink);
    std::printf("| %zu KB | %.2f | %.2f | %.2f |\n", kb, other, own, other / own);
  }
  std::fprintf(stderr, "(checksum %g)\n", sink);
  return 0;
}
