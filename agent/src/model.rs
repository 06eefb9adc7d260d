//! What the search needs from a network: batched initial and recurrent inference (MuZero's
//! h + f and g + f) on flat f32 buffers, so that one call serves every env of a batch.

/// Outputs of one batched inference (B rows). Values and rewards are scalars (a categorical
/// head is decoded by the model).
#[derive(Clone, Debug, Default)]
pub struct Inference {
    /// B × hidden_size, the next hidden states.
    pub hidden: Vec<f32>,
    /// B rewards (0 after `initial`).
    pub reward: Vec<f32>,
    /// B values.
    pub value: Vec<f32>,
    /// B × actions policy logits.
    pub logits: Vec<f32>,
}

impl Inference {
    /// Size every buffer for `batch` rows (no reallocation once large enough).
    pub fn resize(&mut self, batch: usize, hidden: usize, actions: usize) {
        self.hidden.resize(batch * hidden, 0.0);
        self.reward.resize(batch, 0.0);
        self.value.resize(batch, 0.0);
        self.logits.resize(batch * actions, 0.0);
    }
}

/// A MuZero model as the search sees it.
pub trait Model {
    /// Length of one hidden state (the latent vector s).
    fn hidden_size(&self) -> usize;
    /// Number of discrete actions, the length of a policy row (9 for SPEC §10's tasks).
    fn actions(&self) -> usize;
    /// Representation then prediction for `batch` observations (`obs` = batch × observation
    /// length, the model's own stacked layout).
    fn initial(&mut self, obs: &[f32], batch: usize, out: &mut Inference);
    /// Dynamics then prediction: `hidden` = B × hidden_size, one action per row.
    fn recurrent(&mut self, hidden: &[f32], actions: &[u8], out: &mut Inference);
}

/// A boxed model is a model (players hold theirs as `Box<dyn Model + Send>`).
impl<M: Model + ?Sized> Model for Box<M> {
    fn hidden_size(&self) -> usize {
        (**self).hidden_size()
    }
    fn actions(&self) -> usize {
        (**self).actions()
    }
    fn initial(&mut self, obs: &[f32], batch: usize, out: &mut Inference) {
        (**self).initial(obs, batch, out)
    }
    fn recurrent(&mut self, hidden: &[f32], actions: &[u8], out: &mut Inference) {
        (**self).recurrent(hidden, actions, out)
    }
}
