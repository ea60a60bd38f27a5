// The huge-page allocator of the large per-particle arrays (core/huge_pages.hpp): large
// storage starts on a 2 MiB boundary (so that the kernel can back it with whole huge pages),
// small storage is plain, and values survive every move between the two.
#include <doctest/doctest.h>

#include <sphflume/core/fields.hpp>
#include <sphflume/core/huge_pages.hpp>

#include <cstdint>
#include <fstream>
#include <numeric>
#include <string>
#include <vector>

using sphflume::BigVector;
using sphflume::Index;
using sphflume::Real;
using sphflume::kHugeFrom;
using sphflume::kHugePage;

namespace {

std::uintptr_t address(const void* p) { return reinterpret_cast<std::uintptr_t>(p); }

// AnonHugePages of this process [kB], or -1 where /proc/self/smaps_rollup is not readable.
long anon_huge_kb() {
  std::ifstream f("/proc/self/smaps_rollup");
  std::string key;
  long kb = 0;
  while (f >> key) {
    if (key == "AnonHugePages:") {
      f >> kb;
      return kb;
    }
  }
  return -1;
}

}  // namespace

TEST_CASE("huge pages: large storage on 2 MiB boundaries, small storage plain") {
  const std::size_t large = kHugeFrom / sizeof(Real) + 1;
  BigVector<Real> big(large, Real(1.5));
  CHECK(address(big.data()) % kHugePage == 0);
  CHECK(big[large - 1] == 1.5);

  BigVector<Real> small(100, Real(2));
  CHECK(small.size() == 100);
  CHECK(small[99] == 2);

  // Growth across the threshold moves the values from plain to advised storage, and back
  // (shrink_to_fit) without changing a bit.
  BigVector<std::int64_t> grow;
  for (std::int64_t k = 0; k < static_cast<std::int64_t>(kHugeFrom / 8 * 3); ++k) grow.push_back(k);
  CHECK(address(grow.data()) % kHugePage == 0);
  std::int64_t bad = 0;
  for (std::size_t k = 0; k < grow.size(); ++k) bad += grow[k] != static_cast<std::int64_t>(k);
  CHECK(bad == 0);
  grow.resize(10);
  grow.shrink_to_fit();
  CHECK(grow.size() == 10);
  CHECK(grow[9] == 9);
}

TEST_CASE("huge pages: a million-particle field registry, resized and permuted") {
  sphflume::FieldRegistry f;
  f.add_real("position", 2, "m", true);
  f.add_real("density", 1, "kg/m^3", true);
  f.add_int("id", "-", true);
  const Index n = 1'000'000;
  f.resize(n);
  auto& pos = f.real("position").data;
  auto& rho = f.real("density").data;
  auto& id = f.integer("id").data;
  CHECK(address(pos.data()) % kHugePage == 0);
  CHECK(address(rho.data()) % kHugePage == 0);
  CHECK(address(id.data()) % kHugePage == 0);
  for (Index i = 0; i < n; ++i) {
    pos[2 * i] = static_cast<Real>(i);
    pos[2 * i + 1] = -static_cast<Real>(i);
    rho[i] = 1000 + static_cast<Real>(i) * 1e-3;
    id[i] = i;
  }
  std::vector<Index> order(static_cast<std::size_t>(n));
  std::iota(order.rbegin(), order.rend(), Index(0));  // reversed
  f.permute(order, true);
  Index bad = 0;
  for (Index i = 0; i < n; ++i) {
    const Index j = n - 1 - i;
    bad += pos[2 * i] != static_cast<Real>(j) || pos[2 * i + 1] != -static_cast<Real>(j) ||
           rho[i] != 1000 + static_cast<Real>(j) * 1e-3 || id[i] != j;
  }
  CHECK(bad == 0);
  // Whether the kernel backed them with huge pages depends on its settings and on free
  // memory (reported, not asserted).
  MESSAGE("AnonHugePages of this process: " << anon_huge_kb() << " kB");
}
