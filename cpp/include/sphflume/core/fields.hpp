// Structure-of-arrays field registry.
//
// Every per-particle quantity is a named field (name, units, components, output flag, and
// whether it is state). Vector fields are stored N x components row-major, so that NumPy sees
// a zero-copy (N, 2) view. Sorting permutes every state field at once; fields that each step
// recomputes before reading them (rates, integrator copies, SPS stress) are not permuted. It
// permutes in place through one scratch buffer, in parallel, so that the storage of a field
// never moves, and views handed to Python stay valid for the lifetime of the simulation.
#pragma once

#include <sphflume/core/huge_pages.hpp>
#include <sphflume/core/real.hpp>

#include <string>
#include <vector>

namespace sphflume {

struct RealField {
  std::string name;
  std::string units;
  int components = 1;
  bool output = true;
  bool state = true;  // carried from step to step (permuted by the sort)
  BigVector<Real> data;  // on huge pages when large (huge_pages.hpp)
};

struct IntField {
  std::string name;
  std::string units;
  bool output = true;
  BigVector<std::int64_t> data;
};

class FieldRegistry {
 public:
  // Adds a field (or returns the existing one of the same name and shape).
  RealField& add_real(const std::string& name, int components, const std::string& units,
                      bool output, bool state = true);
  IntField& add_int(const std::string& name, const std::string& units, bool output);

  bool has(const std::string& name) const;
  RealField& real(const std::string& name);
  const RealField& real(const std::string& name) const;
  IntField& integer(const std::string& name);
  const IntField& integer(const std::string& name) const;

  std::vector<RealField>& real_fields() { return reals_; }
  const std::vector<RealField>& real_fields() const { return reals_; }
  std::vector<IntField>& int_fields() { return ints_; }
  const std::vector<IntField>& int_fields() const { return ints_; }

  Index size() const { return size_; }
  // Only before the first view is handed out: resizing may move storage.
  void resize(Index n);
  // new[i] = old[order[i]] for every state field.
  void permute(const std::vector<Index>& order, bool parallel = false);

 private:
  Index size_ = 0;
  // std::vector<RealField> would move its elements' buffers on growth of the outer vector,
  // but moving a std::vector keeps its heap buffer, so data pointers stay valid.
  std::vector<RealField> reals_;
  std::vector<IntField> ints_;
  BigVector<Real> scratch_real_;
  BigVector<std::int64_t> scratch_int_;
};

}  // namespace sphflume
